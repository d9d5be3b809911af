"""SCIP (pyscipopt): the MIQP with a separable epigraph objective, solved in a child process.

The model: one ``t_k >= w_k (x_k - x0_k)^2`` per continuous variable with a non-zero weight and the
objective ``sum t_k``, scaled by ``OBJECTIVE_SCALE`` (x 1e4, i.e. divided by ``D^2 * 1e-4``). One
epigraph row for the whole sum (what :meth:`ScipBackend.build_model` still writes for
:mod:`~sdm_core.refine.export`) has a weak outer approximation: its bound stalled short of the optimum,
and its cuts ran SoPlex into "unresolved numerical troubles" (SCIP's "error in LP solver").

Measured on 78 cases (3 seeds of every cell of `sdm_core.bench.refine.FAMILIES`, clean and perturbed,
and the 12 analyzed real structures of tests/refine/data/real), 20 s limit, against `disjunctive`: 60
certified with the same optimum before (17 time limits, 1 "error in LP solver"), 78 after; none called
optimal with a worse objective either way. Each setting, measured on the same cases:

- ``numerics/feastol`` 1e-9: default tolerances accepted a point 1e-3 above the optimum;
- ``numerics/epsilon`` 1e-10 (default 1e-9): with 1e-9 the bound stalled about 1.3e-7 D^2 below the
  optimum on perturbed stacks (tens of thousands of nodes, no progress); 1e-12 ran some into unstable
  LPs and the time limit;
- ``limits/absgap`` 1e-7 D^2 (1e-3 in scaled units) and ``limits/gap`` 0: only an absolute gap within
  1e-7 D^2 certifies optimality here, so a relative-gap stop above it would be wasted; a stop on the gap
  limit is ``optimal`` only when the absolute gap is within 1e-7 D^2, else ``time_limit`` with a message;
- the components presolver is off (it solved each of the separable model's components as its own SCIP,
  3-7 s on 8-part chairs), and so is the MPEC heuristic (half the time on the real 24-part table);
- the separable epigraph itself: with every other setting here but one epigraph row, 3 of the 12 real
  structures still ended in "error in LP solver";
- a start point: the exact node QP (:func:`~sdm_core.refine.formulation.node_qp`) on the containment
  branches the input boxes violate least (on clean inputs, the input itself). SCIP checks it against its
  own tolerances and proves the bound itself; the start only prunes earlier (perturbed 30-part stacks:
  median 3.9 s to 0.6 s; clean ones, which SCIP alone sometimes found no point for in 20 s: 0.2 s).

The model is built and solved in a forked child process (Linux; elsewhere in this process), so that the
time limit holds: SCIP can stay in its nonlinear propagation far past ``limits/time`` (reported: 8
minutes past a 60 s limit on a perturbed 14-part stack). The parent prepares every array (no linear algebra in the child), receives
only numbers and arrays through a pipe (each new incumbent, then the final outcome) and kills the child
``_KILL_AFTER`` past the limit. SCIP's "error in LP solver" and any other exception in the child become
the status ``error``, never an exception. The polishing (exact QP on SCIP's branches) happens in `refine`.
"""

from __future__ import annotations

import time

import numpy as np

from ...exceptions import InvalidInputError
from .._child import run_in_child
from ..formulation import decode_branches
from ..problem import RefinementProblem
from ..result import BackendOutcome, Status
from ..scip_model import OBJECTIVE_SCALE, ModelData, build, model_data
from ..tolerances import TOL
from .base import SolverBackend, register_backend

_STATUS = {"optimal": Status.OPTIMAL, "gaplimit": Status.OPTIMAL, "infeasible": Status.INFEASIBLE,
           "timelimit": Status.TIME_LIMIT, "inforunbd": Status.INFEASIBLE,
           # limits a user can set through `options`: stopped early, like a time limit (best point, gap)
           "nodelimit": Status.TIME_LIMIT, "totalnodelimit": Status.TIME_LIMIT, "stallnodelimit": Status.TIME_LIMIT,
           "sollimit": Status.TIME_LIMIT, "bestsollimit": Status.TIME_LIMIT, "memlimit": Status.TIME_LIMIT,
           "restartlimit": Status.TIME_LIMIT, "userinterrupt": Status.TIME_LIMIT}
"""SCIP's status -> ours (one table; anything else is ``error``)."""
_PARAMS = {
    "numerics/feastol": 1e-9,
    "numerics/epsilon": 1e-10,
    "limits/gap": 0.0,
    "limits/absgap": TOL.certified_gap * OBJECTIVE_SCALE,  # 1e-7 D^2
    "constraints/components/maxprerounds": 0,
    "constraints/components/propfreq": -1,
    "heuristics/mpec/freq": -1,
    "display/verblevel": 0,
}
"""SCIP parameters of every solve (see the module docstring); `options` are applied after them."""
_KILL_AFTER = (1.25, 1.0)
"""The parent kills the child ``1.25 * time_limit + 1.0`` s after the solve started."""


class _OptionError(Exception):
    pass


def _solve_scip(data: ModelData, deadline: float, options: dict, send) -> dict:
    """Build and solve (in the child); `send(payload)` reports each new incumbent.

    Returns the final outcome as numbers and arrays: native status, ``v`` (``[v, delta]``, or None),
    ``objective`` and ``bound`` (normalized), ``nodes``.
    """
    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    model, x = build(data, separable=True)

    class Incumbents(Eventhdlr):
        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.BESTSOLFOUND, self)

        def eventexit(self):
            self.model.dropEvent(SCIP_EVENTTYPE.BESTSOLFOUND, self)

        def eventexec(self, event):
            sol = self.model.getBestSol()
            v = np.array([self.model.getSolVal(sol, var) for var in x])
            bound = self.model.getDualbound() / OBJECTIVE_SCALE
            send({"v": v, "objective": self.model.getSolObjVal(sol) / OBJECTIVE_SCALE,
                               "bound": bound if np.isfinite(bound) else float("nan")})

    model.includeEventhdlr(Incumbents(), "sdm_incumbents", "sends each new incumbent to the parent")
    for key, value in {**_PARAMS, "limits/time": max(deadline - time.perf_counter(), 0.0)}.items():
        model.setParam(key, value)
    for key, value in options.items():
        try:
            model.setParam(key, value)
        except (KeyError, ValueError, TypeError) as err:
            raise _OptionError(f"SCIP refused the option {key!r}={value!r}: {err}") from None
    model.optimize()
    n_sols = model.getNSols()
    return {"native": model.getStatus(), "v": np.array([model.getVal(var) for var in x]) if n_sols else None,
            "objective": model.getPrimalbound() / OBJECTIVE_SCALE if n_sols else float("inf"),
            "bound": model.getDualbound() / OBJECTIVE_SCALE, "nodes": int(model.getNNodes())}


@register_backend("scip")
class ScipBackend(SolverBackend):
    requires, extra = ("pyscipopt",), "scip"
    description = "SCIP through pyscipopt; separable epigraph objective, in a child process killed past its limit"

    def build_model(self, problem: RefinementProblem, *, separable: bool = False):
        """The pyscipopt Model of `problem` and its variables; (None, None) when its equalities contradict.

        ``separable=False`` (what `export_problem` writes): one epigraph variable ``objective`` bounds
        the whole scaled objective. ``separable=True``: the model :meth:`solve` runs, one ``t{k}`` per
        weighted variable. Neither carries the solve's parameters or start point.
        """
        data = model_data(problem, start=False)
        if data is None:
            return None, None
        return build(data, separable=separable)

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        import pyscipopt  # noqa: F401 - loaded here, so that the child never imports

        start = time.perf_counter()
        options = dict(options or {})
        data = model_data(problem, start=True)
        if data is None:
            return BackendOutcome(Status.INFEASIBLE, nodes=0, native="equalities inconsistent",
                                  solve_time=time.perf_counter() - start)
        deadline = start + float(time_limit)
        got = run_in_child(lambda send: _solve_scip(data, deadline, options, send),
                           kill_at=start + _KILL_AFTER[0] * time_limit + _KILL_AFTER[1])
        elapsed = time.perf_counter() - start
        n = problem.n_continuous
        if got.kind == "killed":
            message = (f"SCIP was stopped {elapsed - time_limit:.1f} s past its time limit of {time_limit:.3g} s "
                       "(it did not stop by itself); ")
            if got.last is None:
                return BackendOutcome(Status.TIME_LIMIT, native="killed", solve_time=elapsed,
                                      message=message + "it had sent no solution")
            v = got.last["v"]
            return BackendOutcome(Status.TIME_LIMIT, v=v[:n], objective=got.last["objective"],
                                  bound=got.last["bound"], branches=decode_branches(problem, v), native="killed",
                                  solve_time=elapsed, message=message + "its best point found so far is returned")
        if got.kind == "error" and got.error_type == "_OptionError":
            raise InvalidInputError(f"`options` must be SCIP parameters with valid values; {got.value}")
        if got.kind != "ok":
            text = got.value if got.kind == "error" else f"SCIP's process {got.value}"
            return BackendOutcome(Status.ERROR, native="error", message=f"SCIP failed: {text}", solve_time=elapsed)
        payload = got.value
        native, v, primal, dual = payload["native"], payload["v"], payload["objective"], payload["bound"]
        status = _STATUS.get(native, Status.ERROR)
        message = ""
        if native == "gaplimit" and primal - dual > TOL.certified_gap:
            # stopped on a gap limit with the bound short of the optimum: not a proof of optimality
            status = Status.TIME_LIMIT
            message = (f"SCIP stopped at its gap limit with a lower bound {primal - dual:.3g} (normalized units) "
                       "below its best point, which is therefore not certified optimal; use backend='disjunctive' "
                       "for an exact answer")
        return BackendOutcome(status, v=None if v is None else v[:n], objective=primal, bound=dual,
                              nodes=payload["nodes"], branches=None if v is None else decode_branches(problem, v),
                              native=native, message=message, solve_time=elapsed)
