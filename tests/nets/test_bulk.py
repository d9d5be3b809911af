"""Generation in bulk: one process, spawned local processes and executors (a dask cluster) write the same
shape folders; a lost task is retried once, then its shapes are reported."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from tests.deps import need
from tests.executors import Lossy

torch = need("torch")

from sdm_core.cli.main import main  # noqa: E402
from sdm_core.exceptions import InvalidInputError  # noqa: E402
from sdm_core.io.shape_folder import read_shape_folder  # noqa: E402
from sdm_core.nets.bulk import generate_many  # noqa: E402
from sdm_core.nets.model import SDMNet  # noqa: E402


def boxes(folder):
    layout, parts = read_shape_folder(folder)
    return layout.names, layout.centers, layout.half_sizes, sum(len(m.vertices) for _, _, m in parts)


def same_folders(a, b, names):
    for name in names:
        na, ca, ha, va = boxes(a / name)
        nb, cb, hb, vb = boxes(b / name)
        assert na == nb and va == vb
        assert np.allclose(ca, cb, atol=1e-6) and np.allclose(ha, hb, atol=1e-6)


def test_chunks_in_processes_and_on_an_executor_write_what_one_process_writes(tmp_path, tiny_model):
    rows = generate_many(tiny_model, 5, tmp_path / "one", seed=3, chunksize=2, preview=False)
    assert [r["index"] for r in rows] == list(range(5)) and [r["name"] for r in rows][0] == "shape_000"
    ok = [r["name"] for r in rows if r["status"] == "ok"]
    assert ok, rows
    # the same latents as SDMNet.generate: the same shapes
    direct = SDMNet.load(tiny_model).generate(5, seed=3)
    assert [s.status.value for s in direct] == [r["status"] for r in rows]
    assert [s.refinement.status.value for s in direct if s.refinement] == [r["refinement"] for r in rows
                                                                         if r["refinement"]]
    with ThreadPoolExecutor(2) as pool:
        assert generate_many(tiny_model, 5, tmp_path / "pool", seed=3, chunksize=2, executor=pool,
                             preview=False) == rows
    assert generate_many(tiny_model, 5, tmp_path / "spawned", seed=3, chunksize=2, workers=2, preview=False) == rows
    same_folders(tmp_path / "one", tmp_path / "pool", ok)
    same_folders(tmp_path / "one", tmp_path / "spawned", ok)


def lost_first_chunk(fail):
    """Loses the first `fail` submissions of the chunk that starts at shape 0 (a killed worker)."""
    return Lossy(fail, workers=1, when=lambda args: args[0][0] == 0)


def test_a_lost_task_is_retried_once_then_its_shapes_are_reported(tmp_path, tiny_model):
    with lost_first_chunk(1) as pool:
        rows = generate_many(tiny_model, 3, tmp_path / "a", chunksize=2, executor=pool, preview=False)
    assert "failed" not in {r["status"] for r in rows} and pool.calls == 3
    with lost_first_chunk(2) as pool:  # the first chunk is lost twice: its two shapes reported, the third made
        rows = generate_many(tiny_model, 3, tmp_path / "b", chunksize=2, executor=pool, preview=False)
    assert [r["status"] for r in rows[:2]] == ["failed", "failed"] and rows[2]["status"] != "failed"
    assert rows[0]["message"] == "its task failed twice (RuntimeError: worker lost)"
    assert not (tmp_path / "b" / "shape_000").exists()


def test_bulk_generation_errors(tmp_path, tiny_model):
    with pytest.raises(InvalidInputError, match="`n` must be an integer >= 1; got 0"):
        generate_many(tiny_model, 0, tmp_path)
    with pytest.raises(InvalidInputError, match="`chunksize` must be an integer >= 1; got 0"):
        generate_many(tiny_model, 1, tmp_path, chunksize=0)
    with pytest.raises(InvalidInputError, match="`workers` and `executor` exclude each other"):
        generate_many(tiny_model, 1, tmp_path, workers=2, executor=ThreadPoolExecutor(1))
    with pytest.raises(InvalidInputError, match="is not a model directory \\(no model.json\\)"):
        generate_many(tmp_path, 1, tmp_path / "out")


def test_sdm_generate_on_an_existing_dask_scheduler(tmp_path, capsys, tiny_model):
    distributed = need("distributed")
    assert main(["generate", str(tiny_model), "-n", "3", "-o", str(tmp_path / "one"), "--seed", "1"]) == 0
    one = capsys.readouterr().out
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert main(["generate", str(tiny_model), "-n", "3", "-o", str(tmp_path / "dask"), "--seed", "1",
                     "--scheduler", cluster.scheduler_address]) == 0
    dask = capsys.readouterr().out
    assert one.replace("one", "dask") == dask and (tmp_path / "dask" / "index.png").exists()
    made = sorted(p.name for p in (tmp_path / "one").glob("shape_*"))
    assert made == sorted(p.name for p in (tmp_path / "dask").glob("shape_*"))
    same_folders(tmp_path / "one", tmp_path / "dask", made)
    json.loads((tmp_path / "dask" / made[0] / "layout.json").read_text())  # complete files
