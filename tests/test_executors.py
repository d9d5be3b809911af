"""The executor seam (sdm_core._executors): one retry of a lost task, then a failure per chunk; a pool
broken by a killed worker; a dask retry that is really a new task."""

import os
import sys
from concurrent.futures import ProcessPoolExecutor

import pytest

from sdm_core._executors import as_executor, run_tasks
from sdm_core.exceptions import InvalidInputError
from tests.deps import need


def _die_on(payload):
    if payload == "die":
        os._exit(3)  # a killed worker (out of memory, kill -9)
    return payload * 2


def _fail_once(payload, marker):
    """Fails the first time it is called for `marker` (a lost worker), then works."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        raise RuntimeError("worker lost")
    return payload + 1


def test_a_pool_broken_by_a_killed_worker_is_reported_per_task_and_nothing_raises():
    seen = []
    import multiprocessing

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        out = run_tasks(pool, _die_on, ["a", "die", "b"], done=lambda k, ok, v: seen.append(k))
    assert sorted(seen) == [0, 1, 2] and len(out) == 3
    assert out[1][0] is False and "BrokenProcessPool" in out[1][1]
    assert all(ok or "BrokenProcessPool" in why for ok, why in out)  # the broken pool takes the others along


def test_a_retry_on_dask_is_a_new_task(tmp_path):
    distributed = need("distributed")
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None, silence_logs=50) as cluster, \
            distributed.Client(cluster) as client:
        out = run_tasks(as_executor(client), _fail_once, [1], str(tmp_path / "marker"))
    assert out == [(True, 2)]


def test_as_executor_refuses_what_cannot_submit():
    with pytest.raises(InvalidInputError, match="`executor` must be a concurrent.futures.Executor or a dask Client; "
                                                "got str"):
        as_executor("tcp://host:8786")


def test_refine_many_shows_no_bar_without_tqdm(monkeypatch, capsys):
    from sdm_core.datasets import make_chair_layout
    from sdm_core.refine import refine_many

    monkeypatch.setitem(sys.modules, "tqdm.auto", None)  # a base install: tqdm comes with [geometry]
    results = refine_many([make_chair_layout(0), make_chair_layout(1)], progress=True)
    assert [r.status.value for r in results] == ["optimal", "optimal"] and capsys.readouterr().err == ""
