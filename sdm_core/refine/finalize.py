"""From a backend's raw outcome to a verified :class:`RefineResult`: polish, check, report."""

from __future__ import annotations

import numpy as np

from ..exceptions import LayoutError
from .conflict import find_conflict
from .formulation import node_qp
from .problem import RefinementProblem
from .result import BRANCH_NAMES, BackendOutcome, RefineResult, Status
from .tolerances import TOL
from .violations import max_violation, violations_of_boxes

__all__ = ["finalize", "VERIFY_TOL"]

VERIFY_TOL = TOL.verify  # the name tests and docs use
"""A solution is reported optimal only if every family holds to VERIFY_TOL * D on the boxes."""


def _gap(objective: float, bound: float) -> float:
    if not (np.isfinite(objective) and np.isfinite(bound)):
        return float("nan")
    diff = objective - bound
    if diff <= TOL.zero_gap:
        return 0.0
    return float(diff / max(abs(objective), 1e-12))


def _branch_names(problem: RefinementProblem, v: np.ndarray) -> dict[str, str]:
    if not problem.edges:
        return {}
    keys = problem.structure.get("edge_keys") if problem.structure is not None else None
    if keys is None:
        support = problem.layout.support
        keys = [f"{support[e.support_index].supporter}->{support[e.support_index].supported}" for e in problem.edges]
        if problem.structure is not None:
            problem.structure["edge_keys"] = keys
    ok = problem.containment_violation(v) <= TOL.naming
    which = np.where(ok[:, 0] & ok[:, 1], 2, np.where(ok[:, 0], 0, np.where(ok[:, 1], 1, 3)))
    names = BRANCH_NAMES[:3] + ("violated",)
    return {key: names[w] for key, w in zip(keys, which.tolist())}


def _bound_active(problem: RefinementProblem, v: np.ndarray) -> tuple[str, ...]:
    names = problem.layout.names
    active = []
    for k in np.flatnonzero((v <= problem.lb + TOL.naming) | (v >= problem.ub - TOL.naming)):
        part, slot = divmod(int(k), 6)
        attr = "center" if slot < 3 else "half_size"
        side = "lower" if v[k] <= problem.lb[k] + TOL.naming else "upper"
        active.append(f"{names[part]}.{attr}.{'xyz'[slot % 3]} {side}")
    return tuple(active)


def finalize(problem: RefinementProblem, outcome: BackendOutcome, backend: str, *, started: float,
             clock, deadline: float | None = None) -> RefineResult:
    """Polish the backend's point (exact QP on its branches), verify it on the boxes, build the result."""
    layout = problem.layout
    params = {"alpha": problem.alpha, "eps": problem.eps, "ground_y": problem.ground_y,
              "bound_pad": problem.bound_pad}
    check = dict(eps=problem.eps, ground_y=problem.ground_y, formulation=problem.formulation)
    input_boxes = (layout.centers, layout.half_sizes)
    scale2 = problem.scale**2
    report = {"status": outcome.native, "objective": outcome.objective * scale2, "bound": outcome.bound * scale2,
              "message": outcome.message}
    common = dict(input_layout=layout, backend=backend, solve_time=outcome.solve_time, nodes=outcome.nodes,
                  backend_report=report, params=params)
    if outcome.status is Status.INFEASIBLE or outcome.v is None:
        common["violations_before"] = violations_of_boxes(layout, [input_boxes], **check)[0]

    if outcome.status is Status.INFEASIBLE:
        # the conflict search may use what is left of the limit, and at least a quarter of it
        if deadline is not None:
            deadline = max(deadline, clock() + 0.25 * (deadline - started))
        conflict, minimal = find_conflict(problem, deadline=deadline)
        text = "; ".join(r.describe() for r in conflict)
        if conflict and not minimal:
            text += " (the time limit stopped the search: these cannot hold together, but a subset may not either)"
        return RefineResult(status=Status.INFEASIBLE, layout=None, objective=float("nan"), bound=float("inf"),
                            gap=float("nan"), branch={}, violations_after={}, bound_active=(), conflict=conflict,
                            message=f"infeasible: these relations cannot hold together: {text}" if conflict
                            else "infeasible (the conflict search found every relation jointly feasible; the "
                            "backend's verdict may be numerical)",
                            total_time=clock() - started, **common)
    if outcome.v is None:
        return RefineResult(status=outcome.status if outcome.status is not Status.OPTIMAL else Status.ERROR,
                            layout=None, objective=float("nan"), bound=outcome.bound * scale2, gap=float("nan"),
                            branch={}, violations_after={}, bound_active=(),
                            message=outcome.message or f"{backend} returned no solution ({outcome.native})",
                            total_time=clock() - started, **common)

    v = np.asarray(outcome.v, dtype=float)
    branches = outcome.branches
    if branches is None:
        branches = np.argmin(problem.containment_violation(v), axis=1)
    if not outcome.polished:
        polished = node_qp(problem).solve(np.asarray(branches, dtype=np.int64))  # also without edges: exact QP
        if polished.feasible:
            v = polished.v
    v = np.clip(v, problem.lb, problem.ub)  # solver noise of order 1e-15 outside the bounds
    objective = problem.objective(v)
    centers, halves = problem.to_boxes(v)
    halves = np.where(halves <= TOL.collapse * problem.scale, 0.0, halves)  # collapsed up to solver noise
    status, message = outcome.status, outcome.message
    collapsed = sorted({layout.names[k] for k in np.flatnonzero((halves <= 0).any(axis=1))})
    if collapsed:
        note = (f"{', '.join(collapsed)} collapsed to zero size: the relations force it (see bound_active); "
                "check them")
        message = f"{message}; {note}" if message else note  # the backend's own message (e.g. uncertified) stays
    try:
        refined = layout.with_boxes(centers, halves, allow_degenerate=True)
    except LayoutError as err:
        common["violations_before"] = violations_of_boxes(layout, [input_boxes], **check)[0]
        return RefineResult(status=Status.ERROR, layout=None, objective=objective, bound=outcome.bound * scale2,
                            gap=float("nan"), branch={}, violations_after={}, bound_active=_bound_active(problem, v),
                            message=f"{backend}'s solution has no valid boxes: {err}",
                            total_time=clock() - started, **common)
    # the input's and the result's violations in one pass, measured on the boxes (not on the problem's rows)
    common["violations_before"], after = violations_of_boxes(layout, [input_boxes, (centers, halves)], **check)
    worst = max_violation(after)
    if status is Status.OPTIMAL and worst > VERIFY_TOL * problem.scale:
        family = max(after, key=after.get)
        status = Status.ERROR
        message = (f"{backend} reported optimal but the boxes violate {family} by {worst:.3g} "
                   f"(> {VERIFY_TOL:g} * D); the backend's report is attached")
    bound = min(outcome.bound, problem.normalized_objective(v)) if np.isfinite(outcome.bound) else outcome.bound
    return RefineResult(status=status, layout=refined, objective=objective, bound=bound * scale2,
                        gap=_gap(outcome.objective, outcome.bound), branch=_branch_names(problem, v),
                        violations_after=after, bound_active=_bound_active(problem, v), message=message,
                        total_time=clock() - started, **common)
