"""Solvers in a child process: results come back, errors become messages, overruns are stopped."""

import os
import re
import time

import numpy as np

from sdm_core.datasets import make_chair_layout, perturb
from sdm_core.refine import Status, refine
from sdm_core.refine._child import CHILD_KILLED, run_in_child
from tests.deps import need


def _arrays(n):
    return {"v": np.arange(n, dtype=float), "pid": os.getpid()}


def _fails():
    raise RuntimeError("error in LP solver")


def _hangs():
    time.sleep(60)


def _prints():
    os.write(1, b"native solver chatter\n")
    os.write(2, b"more chatter on fd 2\n")
    return 1


def test_a_child_returns_its_arrays():
    kind, value = run_in_child(_arrays, (5,), timeout=30.0)
    assert kind == "ok" and value["v"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0] and value["pid"] != os.getpid()


def test_a_child_that_raises_returns_the_message():
    assert run_in_child(_fails, (), timeout=30.0) == ("error", "RuntimeError: error in LP solver")


def test_a_child_past_its_timeout_is_stopped():
    started = time.perf_counter()
    assert run_in_child(_hangs, (), timeout=0.5) == (CHILD_KILLED, None)
    assert time.perf_counter() - started < 30  # a sanity bound, far above the 0.5 s: the child did not run out its 60 s


def test_a_child_prints_nothing(capfd):
    assert run_in_child(_prints, (), timeout=30.0) == ("ok", 1)
    out, err = capfd.readouterr()
    assert "chatter" not in out + err


def test_bonmin_stopped_past_its_limit_reports_a_time_limit(monkeypatch):
    need("casadi")
    from sdm_core.refine.backends import bonmin

    monkeypatch.setattr(bonmin, "run_in_child", lambda fn, args, timeout: (CHILD_KILLED, None))
    got = refine(perturb(make_chair_layout(0), 0), backend="bonmin", time_limit=2.0)
    assert got.status is Status.TIME_LIMIT and got.layout is None
    assert re.search(r"Bonmin did not return at its [\d.]+ s limit; its process was stopped after [\d.]+ s \(no "
                     r"solution\)", got.message)
    monkeypatch.setattr(bonmin, "run_in_child", lambda fn, args, timeout: ("error", "RuntimeError: boom"))
    got = refine(perturb(make_chair_layout(0), 0), backend="bonmin")
    assert got.status is Status.ERROR and "Bonmin failed: RuntimeError: boom" in got.message
