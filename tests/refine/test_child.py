"""Solvers in a child process: results come back, errors become messages, overruns are stopped."""

import os
import re
import time
from functools import partial

import numpy as np

import sdm_core.refine
from sdm_core.datasets import make_chair_layout, perturb
from sdm_core.refine import Status
from sdm_core.refine._child import ChildOutcome, run_in_child
from tests.deps import need

# these tests are about the paper's MIQP (formulation="paper"); the contact formulation is tested in test_contact.py
refine = partial(sdm_core.refine.refine, formulation="paper")


def _arrays(send, n=5):
    send({"step": 1})
    return {"v": np.arange(n, dtype=float), "pid": os.getpid()}


def _fails(send):
    raise RuntimeError("error in LP solver")


def _hangs(send):
    send({"v": np.ones(3)})
    time.sleep(60)


def _crashes(send):
    os.kill(os.getpid(), 11)


def _prints(send):
    os.write(1, b"native solver chatter\n")
    os.write(2, b"more chatter on fd 2\n")
    return 1


def test_a_child_returns_its_arrays():
    got = run_in_child(_arrays, kill_at=time.perf_counter() + 30.0)
    assert got.kind == "ok" and got.value["v"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0] and got.last == {"step": 1}
    assert got.value["pid"] != os.getpid()


def test_a_child_that_raises_returns_the_message():
    got = run_in_child(_fails, kill_at=time.perf_counter() + 30.0)
    assert (got.kind, got.value, got.error_type) == ("error", "error in LP solver", "RuntimeError")
    got = run_in_child(_crashes, kill_at=time.perf_counter() + 30.0)
    assert (got.kind, got.value) == ("crashed", "ended without a result (signal SIGSEGV)")


def test_a_child_past_its_timeout_is_stopped():
    started = time.perf_counter()
    got = run_in_child(_hangs, kill_at=started + 0.5)
    assert got.kind == "killed" and got.last["v"].tolist() == [1.0, 1.0, 1.0]
    assert time.perf_counter() - started < 30  # a sanity bound, far above the 0.5 s: the child did not run out its 60 s


def test_a_child_prints_nothing(capfd):
    assert run_in_child(_prints, kill_at=time.perf_counter() + 30.0).value == 1
    out, err = capfd.readouterr()
    assert "chatter" not in out + err


def test_bonmin_stopped_past_its_limit_reports_a_time_limit(monkeypatch):
    need("casadi")
    from sdm_core.refine.backends import bonmin

    monkeypatch.setattr(bonmin, "run_in_child", lambda work, kill_at: ChildOutcome("killed"))
    got = refine(perturb(make_chair_layout(0), 0), backend="bonmin", time_limit=2.0)
    assert got.status is Status.TIME_LIMIT and got.layout is None
    assert re.search(r"Bonmin did not return at its [\d.]+ s limit; its process was stopped after [\d.]+ s \(no "
                     r"solution\)", got.message)
    monkeypatch.setattr(bonmin, "run_in_child", lambda work, kill_at: ChildOutcome("error", "boom", None, "RuntimeError"))
    got = refine(perturb(make_chair_layout(0), 0), backend="bonmin")
    assert got.status is Status.ERROR and "Bonmin failed: boom" in got.message


def test_bonmin_runs_inside_refine_many_workers():
    """refine_many's pool workers are daemonic (multiprocessing refuses them children): the os.fork runner
    works there."""
    need("casadi")
    from sdm_core.refine import refine_many

    layouts = [perturb(make_chair_layout(s), s) for s in range(3)]
    got = refine_many(layouts, workers=2, chunksize=1, backend="bonmin")
    assert [r.status for r in got] == [Status.OPTIMAL] * 3
