"""refine_many on an executor: any concurrent.futures.Executor or a dask Client (a real LocalCluster with two
worker processes), the same results as one process, a bad layout or a failed task reported per item."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from sdm_core.datasets import make_chair_layout, make_table_layout, perturb
from sdm_core.exceptions import InvalidInputError
from sdm_core.refine import refine, refine_many
from sdm_core.refine.api import _without_meshes
from tests.deps import need
from tests.executors import Lossy


def batch(n=10):
    layouts = [perturb(make_chair_layout(s), s) for s in range(n // 2)]
    layouts += [perturb(make_table_layout(s), s) for s in range(n - n // 2)]
    return layouts


def collapsed():
    """A layout refine raises on (a zero half size: a collapsed part of an earlier refinement)."""
    layout = make_chair_layout(0)
    halves = layout.half_sizes.copy()
    halves[0, 1] = 0.0
    return layout.with_boxes(layout.centers, halves, allow_degenerate=True)


def same(got, want):
    assert [r.status for r in got] == [r.status for r in want]
    for a, b in zip(got, want):
        if b.layout is not None:
            assert a.objective == pytest.approx(b.objective, rel=1e-9, abs=1e-15)
            assert np.allclose(a.layout.centers, b.layout.centers, atol=1e-12)


def test_a_thread_pool_gives_what_one_process_gives_and_a_bad_layout_is_its_own_error():
    layouts = batch(8)
    layouts.insert(3, collapsed())
    want = [refine(layout) for layout in layouts[:3] + layouts[4:]]
    with ThreadPoolExecutor(2) as pool:
        got = refine_many(layouts, executor=pool, chunksize=3)
    assert got[3].status.value == "error" and "LayoutError" in got[3].message and "collapsed" in got[3].message
    assert got[3].input_layout is layouts[3]
    same(got[:3] + got[4:], want)
    assert all(r.input_layout is layout for r, layout in zip(got, layouts))


def test_a_failed_task_is_retried_once_then_its_layouts_are_reported_and_the_rest_kept():
    layouts = batch(6)
    want = [refine(layout) for layout in layouts]
    with Lossy(1) as pool:  # the first chunk's task fails once: retried, nothing lost
        same(refine_many(layouts, executor=pool, chunksize=2), want)
        assert pool.calls == 4
    with Lossy(10 ** 6) as pool:  # every task fails twice: every layout reported, by name of the cause
        got = refine_many(layouts, executor=pool, chunksize=4)
    assert [r.status.value for r in got] == ["error"] * 6
    assert all("its task failed twice (RuntimeError: worker lost)" in r.message for r in got)


def test_meshes_stay_home():
    """What goes to another process is boxes and relations; the results carry the caller's own parts back."""
    trimesh = need("trimesh")
    from sdm_core.structures import Part

    base = perturb(make_chair_layout(1), 1)
    layout = base.replace(parts=[Part(p.name, p.label, p.box, mesh=trimesh.creation.box(extents=2 * p.half_size))
                                 for p in base.parts])
    light = _without_meshes(layout)
    assert all(p.mesh is None for p in light.parts) and all(p.mesh is not None for p in layout.parts)
    assert light.names == layout.names and np.array_equal(light.centers, layout.centers)
    with ThreadPoolExecutor(1) as pool:
        (got,) = refine_many([layout], executor=pool)
    assert got.status.value == "optimal" and all(p.mesh is not None for p in got.layout.parts)


def test_executor_errors():
    with pytest.raises(InvalidInputError, match="`executor` must be a concurrent.futures.Executor or a dask Client; "
                                                "got object"):
        refine_many(batch(2), executor=object())


def test_a_local_dask_cluster_of_two_processes_gives_what_one_process_gives():
    distributed = need("distributed")
    layouts = batch(10)
    layouts.insert(5, collapsed())
    want = [refine(layout) for layout in layouts[:5] + layouts[6:]]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster, distributed.Client(cluster) as client:
        got = refine_many(layouts, executor=client, chunksize=3)
    assert got[5].status.value == "error" and "collapsed" in got[5].message
    same(got[:5] + got[6:], want)


def test_sdm_refine_many_files_on_an_existing_dask_scheduler(tmp_path, capsys):
    distributed = need("distributed")
    from sdm_core.cli.main import main
    from sdm_core.io import write_layout

    files = []
    for k, layout in enumerate(batch(4)):
        files.append(str(write_layout(layout, tmp_path / "in" / f"shape_{k}.json")))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert main(["refine", *files, "-o", str(tmp_path / "out"), "--scheduler", cluster.scheduler_address]) == 0
    assert "4 inputs: 4 optimal" in capsys.readouterr().out
    import json

    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["scheduler"].startswith("tcp://") and summary["counts"] == {"optimal": 4}
    assert main(["refine", *files, "-o", str(tmp_path / "bad"), "--scheduler", "tcp://127.0.0.1:9"]) == 1
    assert "--scheduler 'tcp://127.0.0.1:9': no dask scheduler answers there" in capsys.readouterr().err
    assert main(["refine", *files, "-o", str(tmp_path / "bad"), "--scheduler", "tcp://x:1", "--workers", "2"]) == 1
    assert "--scheduler and --workers exclude each other" in capsys.readouterr().err


def test_chunks_go_out_compact_each_kind_of_layout_once_and_come_back_whole():
    import pickle

    from sdm_core.refine.api import _pack, _unpack

    layouts = [perturb(make_chair_layout(s), s) for s in range(40)]
    payload = _pack(layouts)
    n, groups = pickle.loads(payload)
    kinds = {tuple(p.name for p in template.parts) for template, *_ in groups}
    assert n == 40 and len(groups) < 10 and len(kinds) == len({layout.names for layout in layouts})
    assert sum(len(members) for _, members, _, _ in groups) == 40
    assert all(not template.extra for template, *_ in groups) and layouts[0].extra  # the metadata stays home
    back = _unpack(payload)
    for a, b in zip(layouts, back):
        assert a.names == b.names and a.support == b.support and a.fixed == b.fixed
        assert np.array_equal(a.centers, b.centers) and np.array_equal(a.half_sizes, b.half_sizes)
        assert [(s.parts, s.plane.tolist()) for s in a.symmetry] == [(s.parts, s.plane.tolist()) for s in b.symmetry]
    # the compact chunk is well under the layouts pickled whole (40 % on these chairs)
    assert len(payload) < 0.5 * len(pickle.dumps([_without_meshes(layout) for layout in layouts]))
    with ThreadPoolExecutor(2) as pool:  # and the results carry the caller's layouts (extra included)
        got = refine_many(layouts[:6], executor=pool, chunksize=4)
    assert all(r.layout.extra == layout.extra for r, layout in zip(got, layouts))


def test_progress_moves_as_chunks_finish(capsys):
    need("tqdm")
    layouts = batch(6)
    with ThreadPoolExecutor(2) as pool:
        refine_many(layouts, executor=pool, chunksize=2, progress=True)
    err = capsys.readouterr().err
    assert "refine: 100%" in err and "6/6" in err
    refine_many(layouts, workers=2, chunksize=2, progress=True)
    err = capsys.readouterr().err
    assert "refine: 100%" in err and "6/6" in err
    refine_many(layouts[:2], progress=False)
    assert capsys.readouterr().err == ""
