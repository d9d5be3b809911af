"""SCIP (pyscipopt): the MIQP with a separable epigraph objective, solved in a child process.

The model: one ``t_k >= w_k (x_k - x0_k)^2`` per continuous variable with a non-zero weight and the
objective ``sum t_k``, scaled by ``OBJECTIVE_SCALE`` (x 1e4, i.e. divided by ``D^2 * 1e-4``). One
epigraph row for the whole sum (what :meth:`ScipBackend.build_model` still writes for
:mod:`~sdm_core.refine.export`) has a weak outer approximation: its bound stalled short of the optimum
(16 of the 72 benchmark and real cases stopped on a 20 s limit, measured in docs/refinement.md).

Settings, each measured on the procedural benchmark cells and the 12 analyzed real structures:

- ``numerics/feastol`` 1e-9: default tolerances accepted a point 1e-3 above the optimum;
- ``numerics/epsilon`` 1e-10 (default 1e-9): with 1e-9 the bound stalled about 1.3e-7 D^2 below the
  optimum on perturbed stacks (tens of thousands of nodes, no progress); 1e-12 made LPs unstable;
- ``limits/absgap`` 1e-7 D^2 (1e-3 in scaled units) and ``limits/gap`` 0: only an absolute gap within
  1e-7 D^2 certifies optimality here, so a relative-gap stop above it would be wasted; a stop on the gap
  limit is ``optimal`` only when the absolute gap is within 1e-7 D^2, else ``time_limit`` with a message;
- the components presolver is off (it solved each of the separable model's components as its own SCIP,
  3-7 s on 8-part chairs), and so is the MPEC heuristic (half the time on the real 24-part table);
- a start point: the exact QP (:func:`~.common.exact_qp`) on the containment branches the input boxes
  violate least. SCIP checks it against its own tolerances and proves the bound itself; the start only
  prunes earlier (perturbed 30-part stacks: 4 s to 0.6 s).

The model is built and solved in a forked child process (Linux; elsewhere in this process), so that the
time limit holds: SCIP can stay in its nonlinear propagation far past ``limits/time`` (8 minutes on a
perturbed 14-part stack). The parent prepares every array (no linear algebra in the child), receives
only numbers and arrays through a pipe (each new incumbent, then the final outcome) and kills the child
``_KILL_AFTER`` past the limit. SCIP's "error in LP solver" and any other exception in the child become
the status ``error``, never an exception. The polishing (exact QP on SCIP's branches) happens in `refine`.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import signal
import struct
import sys
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ...exceptions import InvalidInputError
from ..problem import RefinementProblem
from ..qp import reduce_equalities
from ..result import BackendOutcome, Status
from ._silence import silenced
from .base import SolverBackend, register_backend

_STATUS = {"optimal": Status.OPTIMAL, "gaplimit": Status.OPTIMAL, "infeasible": Status.INFEASIBLE,
           "timelimit": Status.TIME_LIMIT, "inforunbd": Status.INFEASIBLE}
OBJECTIVE_SCALE = 1e4  # normalized objective * 1e4 = objective / (D^2 * 1e-4)
#: a gap-limit stop counts as optimal only when the bound is this close (normalized units, 1e-7 D^2)
_CERTIFIED_GAP = 1e-7
_PARAMS = {
    "numerics/feastol": 1e-9,
    "numerics/epsilon": 1e-10,
    "limits/gap": 0.0,
    "limits/absgap": _CERTIFIED_GAP * OBJECTIVE_SCALE,
    "constraints/components/maxprerounds": 0,
    "constraints/components/propfreq": -1,
    "heuristics/mpec/freq": -1,
    "display/verblevel": 0,
}
"""SCIP parameters of every solve (see the module docstring); `options` are applied after them."""
_KILL_AFTER = (1.25, 1.0)
"""The parent kills the child ``1.25 * time_limit + 1.0`` s after the solve started."""
_USE_CHILD = sys.platform.startswith("linux")  # fork without exec is unsafe on macOS; Windows has none


@dataclass(frozen=True, eq=False)
class _ModelData:
    """What the model is built from: numpy arrays only (the child does no linear algebra).

    ``x`` is ``[v, delta]``; ``weights`` and ``x0`` cover the continuous part, ``weights`` already
    scaled; ``start`` is a complete start point ``(n_variables,) float`` or None.
    """

    lb: np.ndarray
    ub: np.ndarray
    integer: np.ndarray
    A_eq: sp.csr_array
    b_eq: np.ndarray
    A_ub: sp.csr_array
    b_ub: np.ndarray
    weights: np.ndarray
    x0: np.ndarray
    start: np.ndarray | None = None


def _model_data(problem: RefinementProblem, *, start: bool) -> _ModelData | None:
    """The arrays of `problem`'s model; None when its equalities contradict each other."""
    from .common import bounds_all, mixed_integer_rows

    lb, ub = bounds_all(problem)
    A_eq, b_eq, A_ub, b_ub = mixed_integer_rows(problem)
    keep, consistent = reduce_equalities(A_eq.toarray(), b_eq)
    if not consistent:
        return None
    return _ModelData(lb, ub, problem.integer, A_eq[keep].tocsr(), b_eq[keep], A_ub.tocsr(), b_ub,
                      problem.weights * OBJECTIVE_SCALE, problem.x0, _start_point(problem) if start else None)


def _start_point(problem: RefinementProblem) -> np.ndarray | None:
    """``[v, delta]`` of the exact QP on the branches the input violates least; None if that QP fails."""
    from .common import exact_qp

    x0 = np.clip(problem.x0, problem.lb, problem.ub)
    branches = np.argmin(problem.containment_violation(x0), axis=1).astype(np.int64)
    try:
        got = exact_qp(problem).solve(branches)
    except Exception:  # noqa: BLE001 - a start point is optional; SCIP solves without one
        return None
    if not got.feasible or got.v is None:
        return None
    v = np.clip(got.v, problem.lb, problem.ub)
    branches = np.argmin(problem.containment_violation(v), axis=1)
    delta = np.stack([branches != 0, branches != 1], axis=1).astype(float).ravel()  # delta_b = 0 enforces b
    return np.concatenate([v, delta])


def _rows(model, A, b, x, sense):
    from pyscipopt import quicksum

    for r in range(A.shape[0]):
        lo, hi = A.indptr[r], A.indptr[r + 1]
        expr = quicksum(float(val) * x[int(col)] for col, val in zip(A.indices[lo:hi], A.data[lo:hi]))
        if sense == "==":
            model.addCons(expr == float(b[r]))
        else:
            model.addCons(expr <= float(b[r]))


def _build(data: _ModelData, *, separable: bool):
    """The pyscipopt Model and its variables ``[v, delta]`` (then the epigraph variables)."""
    import pyscipopt
    from pyscipopt import quicksum

    model = pyscipopt.Model("sdm_refine")
    model.hideOutput()
    x = [model.addVar(name=f"x{k}", lb=float(data.lb[k]), ub=float(data.ub[k]),
                      vtype="B" if data.integer[k] else "C") for k in range(len(data.lb))]
    _rows(model, data.A_eq, data.b_eq, x, "==")
    _rows(model, data.A_ub, data.b_ub, x, "<=")
    w, x0 = data.weights, data.x0
    if separable:
        terms = np.flatnonzero(w)
        t = [model.addVar(name=f"t{k}", lb=0.0, ub=None) for k in terms]
        for k, t_k in zip(terms, t):
            model.addCons(float(w[k]) * (x[k] - float(x0[k])) * (x[k] - float(x0[k])) <= t_k)
        model.setObjective(quicksum(t), "minimize")
    else:
        t = [model.addVar(name="objective", lb=0.0, ub=None)]
        model.addCons(quicksum(float(w[k]) * (x[k] - float(x0[k])) * (x[k] - float(x0[k]))
                               for k in range(len(x0))) <= t[0])
        model.setObjective(t[0], "minimize")
    if data.start is not None:
        sol = model.createSol()
        for var, value in zip(x, data.start):
            model.setSolVal(sol, var, float(value))
        v = data.start[: len(x0)]
        if separable:
            for k, t_k in zip(terms, t):
                model.setSolVal(sol, t_k, float(w[k] * (v[k] - x0[k]) ** 2))
        else:
            model.setSolVal(sol, t[0], float(np.sum(w * (v - x0) ** 2)))
        model.addSol(sol)  # checked by SCIP when the problem is transformed (rejected if infeasible)
    return model, x


class _OptionError(Exception):
    pass


def _solve_scip(data: _ModelData, deadline: float, options: dict, send) -> dict:
    """Build and solve (in the child); `send(kind, payload)` reports each new incumbent.

    Returns the final outcome as numbers and arrays: native status, ``v`` (``[v, delta]``, or None),
    ``objective`` and ``bound`` (normalized), ``nodes``.
    """
    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    model, x = _build(data, separable=True)
    n = len(data.x0)

    class Incumbents(Eventhdlr):
        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.BESTSOLFOUND, self)

        def eventexec(self, event):
            sol = self.model.getBestSol()
            v = np.array([self.model.getSolVal(sol, var) for var in x[:n]])
            bound = self.model.getDualbound() / OBJECTIVE_SCALE
            send("incumbent", {"v": v, "objective": self.model.getSolObjVal(sol) / OBJECTIVE_SCALE,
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


# -- the child process -------------------------------------------------------------------------------

_HEADER = struct.Struct("<Q")


def _write_message(fd: int, kind: str, payload) -> None:
    data = pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _child(fd: int, parent: int, data: _ModelData, deadline: float, options: dict) -> None:
    """Runs in the forked child (fds 1 and 2 already /dev/null); never returns."""
    code = 0
    try:
        try:
            ctypes_prctl = __import__("ctypes").CDLL(None).prctl
            ctypes_prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: die with the parent
        except (OSError, AttributeError):  # pragma: no cover - not glibc
            pass
        if os.getppid() != parent:  # the parent died before prctl
            os._exit(1)
        try:
            kind, payload = "final", _solve_scip(data, deadline, options, lambda k, p: _write_message(fd, k, p))
        except _OptionError as err:
            kind, payload = "option", str(err)
        except BaseException as err:  # noqa: BLE001 - SCIP raises a bare Exception on LP numerical trouble
            kind, payload = "error", str(err) or type(err).__name__
        _write_message(fd, kind, payload)
    except BaseException:  # noqa: BLE001 - nothing may escape a forked child into the caller's code
        code = 1
    finally:
        os._exit(code)  # no cleanup: SCIP's memory goes with the process


def _run_in_child(data: _ModelData, start: float, time_limit: float, options: dict):
    """Fork, solve in the child, collect its messages until the final one or the kill deadline.

    Returns ``(final, incumbent, killed_after)``: ``final`` is ``(kind, payload)`` or None, ``incumbent``
    the last incumbent payload (or None), ``killed_after`` the seconds past the limit when killed.
    """
    read_fd, write_fd = os.pipe()
    kill_at = start + _KILL_AFTER[0] * time_limit + _KILL_AFTER[1]
    with silenced():  # flushes every stream, then fds 1 and 2 are /dev/null: the child inherits them
        pid = os.fork()
        if pid == 0:
            os.close(read_fd)
            _child(write_fd, os.getppid(), data, start + time_limit, options)
    os.close(write_fd)
    final = incumbent = None
    killed_after = None
    buffer = b""
    try:
        while final is None:
            remaining = kill_at - time.perf_counter()
            if remaining <= 0:
                killed_after = time.perf_counter() - start - time_limit
                break
            ready, _, _ = select.select([read_fd], [], [], remaining)
            if not ready:
                continue
            chunk = os.read(read_fd, 1 << 16)
            if not chunk:  # the child ended without a final message
                break
            buffer += chunk
            while len(buffer) >= _HEADER.size:
                (size,) = _HEADER.unpack_from(buffer)
                if len(buffer) < _HEADER.size + size:
                    break
                kind, payload = pickle.loads(buffer[_HEADER.size:_HEADER.size + size])
                buffer = buffer[_HEADER.size + size:]
                if kind == "incumbent":
                    incumbent = payload
                else:
                    final = (kind, payload)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)  # done or over time: nothing of the child is needed any more
        _, wait_status = os.waitpid(pid, 0)
        os.close(read_fd)
    if final is None and killed_after is None:
        final = ("error", f"SCIP's process ended without a result ({_describe_exit(wait_status)})")
    return final, incumbent, killed_after


def _describe_exit(wait_status: int) -> str:
    if os.WIFSIGNALED(wait_status):
        return f"signal {signal.Signals(os.WTERMSIG(wait_status)).name}"
    return f"exit code {os.WEXITSTATUS(wait_status)}"


def _run_here(data: _ModelData, start: float, time_limit: float, options: dict):
    """The same as :func:`_run_in_child` in this process (no fork): SCIP's own time limit only."""
    with silenced():
        try:
            final = ("final", _solve_scip(data, start + time_limit, options, lambda kind, payload: None))
        except _OptionError as err:
            final = ("option", str(err))
        except Exception as err:  # noqa: BLE001 - SCIP raises a bare Exception on LP numerical trouble
            final = ("error", str(err) or type(err).__name__)
    return final, None, None


def _branches(problem: RefinementProblem, v: np.ndarray | None) -> np.ndarray | None:
    if v is None or not problem.n_edges or len(v) < problem.n_variables:
        return None
    delta = np.round(v[problem.n_continuous:problem.n_variables]).reshape(-1, 2)
    return np.where(delta[:, 0] < 0.5, 0, 1).astype(np.int64)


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
        data = _model_data(problem, start=False)
        if data is None:
            return None, None
        return _build(data, separable=separable)

    def solve(self, problem: RefinementProblem, *, time_limit: float = 60.0, options=None) -> BackendOutcome:
        import pyscipopt  # noqa: F401 - loaded here, so that the child never imports

        start = time.perf_counter()
        options = dict(options or {})
        data = _model_data(problem, start=True)
        if data is None:
            return BackendOutcome(Status.INFEASIBLE, nodes=0, native="equalities inconsistent",
                                  solve_time=time.perf_counter() - start)
        run = _run_in_child if _USE_CHILD else _run_here
        (kind, payload), incumbent, killed_after = run(data, start, float(time_limit), options)
        elapsed = time.perf_counter() - start
        n = problem.n_continuous
        if killed_after is not None:
            v = None if incumbent is None else incumbent["v"][:n]
            found = ("the best point it had sent is returned" if v is not None
                     else "it had sent no solution")
            return BackendOutcome(Status.TIME_LIMIT, v=v, objective=incumbent["objective"] if v is not None
                                  else float("inf"), bound=incumbent["bound"] if v is not None else float("nan"),
                                  native="killed", solve_time=elapsed,
                                  message=f"SCIP was stopped {killed_after:.1f} s past its time limit of "
                                          f"{time_limit:g} s (it did not stop by itself); {found}")
        if kind == "option":
            raise InvalidInputError(f"`options` must be SCIP parameters with valid values; {payload}")
        if kind == "error":
            return BackendOutcome(Status.ERROR, native="error", message=f"SCIP failed: {payload}", solve_time=elapsed)
        native, v, primal, dual = payload["native"], payload["v"], payload["objective"], payload["bound"]
        status = _STATUS.get(native, Status.ERROR)
        message = ""
        if native == "gaplimit" and primal - dual > _CERTIFIED_GAP:
            # stopped on a gap limit with the bound short of the optimum: not a proof of optimality
            status = Status.TIME_LIMIT
            message = (f"SCIP stopped at its gap limit with a lower bound {primal - dual:.3g} (normalized units) "
                       "below its best point, which is therefore not certified optimal; use backend='disjunctive' "
                       "for an exact answer")
        return BackendOutcome(status, v=None if v is None else v[:n], objective=primal, bound=dual,
                              nodes=payload["nodes"], branches=_branches(problem, v), native=native,
                              message=message, solve_time=elapsed)
