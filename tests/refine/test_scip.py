"""The scip backend: its child process (time limit, errors, output) and what it certifies."""

import os
import re
import signal
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
import pytest

import sdm_core.refine
from sdm_core import read_layout
from sdm_core.bench.refine import make_instances
from sdm_core.exceptions import InvalidInputError
from sdm_core.refine import Status
from sdm_core.refine.backends import scip
from sdm_core.structures import Box, Layout, Part, Support
from tests.deps import need

# these tests are about the paper's MIQP (formulation="paper"); the contact formulation is tested in test_contact.py
refine = partial(sdm_core.refine.refine, formulation="paper")
build_problem = partial(sdm_core.refine.build_problem, formulation="paper")

need("pyscipopt")

REAL = Path(__file__).parent / "data" / "real"


def _problem():
    return build_problem(make_instances("stack", 10, [0], True)[0])


def _solve(problem, **kwargs):
    return scip.ScipBackend().solve(problem, **kwargs)


def _hangs_after_one_point(data, deadline, options, send):
    send({"v": data.start, "objective": 1.0, "bound": 0.5})
    time.sleep(60)


def _hangs(data, deadline, options, send):
    time.sleep(60)


def _lp_error(data, deadline, options, send):
    raise Exception("SCIP: error in LP solver!")  # what pyscipopt raises on SCIP_LPERROR


def _crashes(data, deadline, options, send):
    os.kill(os.getpid(), signal.SIGSEGV)


def _prints(data, deadline, options, send):
    sys.stdout.write("python chatter\n")
    os.write(1, b"C chatter on fd 1\n")
    os.write(2, b"C chatter on fd 2\n")
    raise Exception("printed and failed")


def test_a_child_stuck_past_its_limit_is_stopped_and_returns_what_it_sent(monkeypatch):
    monkeypatch.setattr(scip, "_solve_scip", _hangs_after_one_point)
    problem = _problem()
    started = time.perf_counter()
    got = _solve(problem, time_limit=0.3)
    assert time.perf_counter() - started < 20  # a sanity bound far below the child's 60 s: it was stopped
    assert got.status is Status.TIME_LIMIT and got.native == "killed"
    assert re.fullmatch(r"SCIP was stopped [\d.]+ s past its time limit of 0.3 s \(it did not stop by itself\); "
                        r"its best point found so far is returned", got.message)
    assert got.v is not None and len(got.v) == problem.n_continuous and got.objective == 1.0
    monkeypatch.setattr(scip, "_solve_scip", _hangs)
    got = _solve(problem, time_limit=0.3)
    assert got.status is Status.TIME_LIMIT and got.v is None and got.message.endswith("it had sent no solution")
    result = refine(problem.layout, backend="scip", time_limit=0.3)
    assert result.status is Status.TIME_LIMIT and result.layout is None and "SCIP was stopped" in result.message


def test_scip_obeys_a_tiny_time_limit_on_a_hard_case():
    problem = build_problem(read_layout(REAL / "Table13.json"))  # 24 parts, 46 edges: about 18 s to certify
    for limit in (1e-9, 0.2):
        started = time.perf_counter()
        got = _solve(problem, time_limit=limit)
        assert time.perf_counter() - started < 10  # a sanity bound (the child is killed at 1.25 limit + 1 s)
        assert got.status is Status.TIME_LIMIT, got.message


def test_errors_in_the_child_become_statuses(monkeypatch):
    monkeypatch.setattr(scip, "_solve_scip", _lp_error)
    got = _solve(_problem(), time_limit=10.0)
    assert got.status is Status.ERROR and got.message == "SCIP failed: SCIP: error in LP solver!"
    result = refine(_problem().layout, backend="scip")
    assert result.status is Status.ERROR and result.layout is None
    assert result.message == "SCIP failed: SCIP: error in LP solver!"
    monkeypatch.setattr(scip, "_solve_scip", _crashes)
    got = _solve(_problem(), time_limit=10.0)
    assert got.status is Status.ERROR
    assert got.message == "SCIP failed: SCIP's process ended without a result (signal SIGSEGV)"


def test_options_reach_scip_and_bad_ones_are_refused():
    problem = _problem()
    got = _solve(problem, time_limit=30.0, options={"limits/time": 0.0})  # applied after the backend's own
    assert got.status is Status.TIME_LIMIT and got.native == "timelimit"
    with pytest.raises(InvalidInputError, match=r"`options` must be SCIP parameters with valid values; SCIP "
                       r"refused the option 'limits/nope'=1: "):
        _solve(problem, options={"limits/nope": 1})
    with pytest.raises(InvalidInputError, match=r"SCIP refused the option 'limits/time'='soon'"):
        refine(problem.layout, backend="scip", options={"limits/time": "soon"})


CERTIFIED = [("stack", 10, 0, True), ("stack", 30, 1, False), ("chair", 8, 1, True), ("stack", 20, 0, True)]


@pytest.mark.parametrize(("family", "size", "seed", "perturbed"), CERTIFIED,
                         ids=[f"{f}{n}-{s}{'-perturbed' if p else ''}" for f, n, s, p in CERTIFIED])
def test_scip_certifies_the_disjunctive_optimum(family, size, seed, perturbed):
    """Each stopped on the time limit before the separable epigraph, epsilon 1e-10 and the start point
    (the clean 30-part stack found no point at all in 20 s)."""
    layout = make_instances(family, size, [seed], perturbed)[0]
    expected = refine(layout, backend="disjunctive")
    got = refine(layout, backend="scip", time_limit=30.0)
    assert got.status is Status.OPTIMAL, got.message
    assert got.objective == pytest.approx(expected.objective, rel=1e-6, abs=1e-9 * layout.size**2)


@pytest.mark.parametrize("name", ["ChairNoArms7", "ChairArms4"])
def test_scip_certifies_real_structures(name):
    """ChairNoArms7 ended in "error in LP solver" with one epigraph row, ChairArms4 on its gap limit
    without a certified bound."""
    layout = read_layout(REAL / f"{name}.json")
    expected = refine(layout, backend="disjunctive")
    got = refine(layout, backend="scip", time_limit=30.0)
    assert got.status is Status.OPTIMAL, got.message
    assert got.objective == pytest.approx(expected.objective, rel=1e-6, abs=1e-9 * layout.size**2)


def test_the_layout_that_ran_scip_into_an_lp_error_certifies():
    """Found by test_agrees_with_enumeration_on_random_small_layouts[scip]: with one epigraph row SCIP's
    LP got into numerical trouble at node ~480 (SoPlex refused the tighter tolerance SCIP asked for)."""
    centers = [[0.231, 0.07, 0.998], [0.963, 0.604, 0.62], [0.768, 0.0, 0.131], [0.872, 0.531, 0.374],
               [0.725, 0.244, 0.167]]
    halves = [[0.333, 0.375, 0.144], [0.21, 0.35, 0.333], [0.351, 0.337, 0.4], [0.126, 0.25, 0.376],
              [0.155, 0.359, 0.333]]
    parts = [Part(f"p{k}", "x", Box(centers[k], halves[k])) for k in range(5)]
    support = [Support("p2", "p0"), Support("p3", "p1"), Support("p3", "p0"), Support("p1", "p0"),
               Support("ground", "p0"), Support("ground", "p1"), Support("ground", "p3")]
    layout = Layout(parts, support)
    expected = refine(layout, backend="enumerate")
    got = refine(layout, backend="scip", time_limit=8.0)
    assert got.status is Status.OPTIMAL, got.message
    assert got.objective == pytest.approx(expected.objective, rel=1e-6, abs=1e-9 * layout.size**2)


def test_nothing_reaches_the_console(capfd, monkeypatch):
    sys.stdout.write("before")  # unflushed in the parent when it forks: must appear once, not twice
    refine(read_layout(REAL / "ChairArms6.json"), backend="scip")
    sys.stdout.write("after\n")
    monkeypatch.setattr(scip, "_solve_scip", _prints)
    got = _solve(_problem(), time_limit=10.0)
    assert got.status is Status.ERROR and got.message == "SCIP failed: printed and failed"
    out, err = capfd.readouterr()
    assert out == "beforeafter\n" and err == ""


def test_build_model_stays_in_process():
    problem = _problem()
    model, x = scip.ScipBackend().build_model(problem)  # the export's model: one epigraph variable
    assert len(x) == problem.n_variables and model.getNVars() == problem.n_variables + 1
    model, x = scip.ScipBackend().build_model(problem, separable=True)
    assert model.getNVars() == problem.n_variables + int(np.count_nonzero(problem.weights))
