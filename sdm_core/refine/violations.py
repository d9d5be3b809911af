"""Constraint violations measured on the boxes themselves, independently of the formulation.

This is the check every result passes before it is called optimal: it reads the layout's boxes and its
relations and evaluates each family of docs/refinement.md directly, in the user's units, under either
formulation (:mod:`sdm_core.refine.contact`).
"""

from __future__ import annotations

import numpy as np

from ..structures import GROUND, Layout, fixed_axes
from .contact import DEFAULT_FORMULATION, check_formulation, default_depth, nesting, stable_bounds

__all__ = ["compute_violations", "violations_of_boxes", "max_violation"]

_AX = {"x": 0, "y": 1, "z": 2}


def compute_violations(layout: Layout, *, eps: float = 0.1, ground_y: float | None = None,
                       reference: Layout | None = None, formulation: str = DEFAULT_FORMULATION) -> dict[str, float]:
    """Largest violation per constraint family (0.0 when a family holds or is empty).

    Parameters
    ----------
    layout : Layout
        The boxes to check.
    eps : float, default=0.1
    ground_y : float, optional
        Default: the lowest bottom face of `reference`.
    reference : Layout, optional
        The input layout: it fixes the side of ``side`` supports, the supporters that bound ``stable``,
        the values of ``fixed`` entries, the default floor and (``contact``) how footprints nest.
        Default: `layout` itself.
    formulation : {"contact", "paper"}, default="contact"

    Returns
    -------
    dict of str to float
        Keys ``symmetry``, ``equal_length``, ``support``, ``ground``, ``containment``, ``stable``,
        ``fixed``; values in the layout's units of length.

    Examples
    --------
    >>> from sdm_core.datasets import make_chair_layout, perturb
    >>> max(compute_violations(make_chair_layout(0)).values())
    0.0
    >>> compute_violations(perturb(make_chair_layout(0), 1))["support"] > 0
    True
    """
    formulation = check_formulation(formulation)
    ref = layout if reference is None else reference
    return violations_of_boxes(ref, [(layout.centers, layout.half_sizes)], eps=eps, ground_y=ground_y,
                               formulation=formulation)[0]


def violations_of_boxes(reference: Layout, boxes, *, eps: float = 0.1, ground_y: float | None = None,
                        formulation: str = DEFAULT_FORMULATION) -> list[dict[str, float]]:
    """:func:`compute_violations` of several sets of boxes against one reference layout, in one pass.

    `boxes` is a sequence of ``(centers, half_sizes)`` pairs ((n, 3) float each, the reference's part
    order); the result has one dict per pair. The refinement checks its input and its result this way
    (the cost is per family, not per set of boxes).
    """
    plan = _plan(reference, formulation)
    if ground_y is None:
        ground_y = plan["ground_y"]
    c = np.stack([np.asarray(b[0], dtype=float) for b in boxes])
    h = np.stack([np.asarray(b[1], dtype=float) for b in boxes])
    B = c.shape[0]
    zero = np.zeros(B)
    out = {}
    if len(plan["sym_i"]):
        i, j, n, d = plan["sym_i"], plan["sym_j"], plan["sym_n"], plan["sym_d"]
        diff = c[:, i] - c[:, j]
        mid = np.abs(((c[:, i] + c[:, j]) * (0.5 * n)).sum(axis=2) + d)
        perp = np.sqrt(((diff - (diff * n).sum(axis=2)[:, :, None] * n) ** 2).sum(axis=2))
        size = np.abs(h[:, i] - h[:, j]).max(axis=2)
        out["symmetry"] = np.maximum(np.maximum(mid, perp), size).max(axis=1)
    else:
        out["symmetry"] = zero
    if len(plan["eq_members"]):
        members, first, t = plan["eq_members"], plan["eq_first"], plan["eq_axis"]
        out["equal_length"] = np.abs(h[:, members, t] - h[:, first, t]).max(axis=1)
    else:
        out["equal_length"] = zero
    g = plan["ground"]
    out["ground"] = np.abs(c[:, g, 1] - h[:, g, 1] - ground_y).max(axis=1) if len(g) else zero
    out["support"] = out["containment"] = zero
    if len(plan["edge_i"]):
        i, j, t, s = plan["edge_i"], plan["edge_j"], plan["edge_t"], plan["edge_s"]
        ci, cj, hi, hj = c[:, i, t], c[:, j, t], h[:, i, t], h[:, j, t]
        # the overlap along the support direction in [a h_j, b h_j] (contact: [0, 2], lo_j <= hi_i <= hi_j
        # in u = s x[t]; paper: [eps, 2 eps]; an edge's Support.depth in place of either)
        depth = s * ((ci + s * hi) - (cj - s * hj))
        own = plan["edge_depth"]  # (E, 2): an edge's Support.depth, NaN where the formulation's range holds
        low, high = np.where(np.isnan(own), np.array(default_depth(formulation, eps)), own).T
        out["support"] = np.maximum(low * hj - depth, depth - high * hj).max(axis=1)
        if formulation == "contact":
            out["containment"] = _nest_violation(c, h, plan["nest"], B)
        else:
            other = plan["edge_other"]  # (E, 3) bool: the two axes orthogonal to t
            lo_i, up_i, lo_j, up_j = c[:, i] - h[:, i], c[:, i] + h[:, i], c[:, j] - h[:, j], c[:, j] + h[:, j]
            i_in_j = np.where(other, np.maximum(lo_j - lo_i, up_i - up_j), -np.inf).max(axis=2)
            j_in_i = np.where(other, np.maximum(lo_i - lo_j, up_j - up_i), -np.inf).max(axis=2)
            out["containment"] = np.minimum(i_in_j, j_in_i).max(axis=1)
    if len(plan["stable_j"]):
        j, a, b, axis = plan["stable_j"], plan["stable_a"], plan["stable_b"], plan["stable_axis"]
        low = (c[:, a, axis] - h[:, a, axis]) - c[:, j, axis]
        high = c[:, j, axis] - (c[:, b, axis] + h[:, b, axis])
        out["stable"] = np.maximum(low, high).max(axis=1)
    else:
        out["stable"] = zero
    if len(plan["fixed_part"]):
        k, is_center, axis = plan["fixed_part"], plan["fixed_center"], plan["fixed_axis"]
        now = np.where(is_center, c[:, k, axis], h[:, k, axis])
        out["fixed"] = np.abs(now - plan["fixed_was"]).max(axis=1)
    else:
        out["fixed"] = zero
    order = ("symmetry", "equal_length", "support", "ground", "containment", "stable", "fixed")
    table = np.maximum(np.stack([out[k] for k in order], axis=1), 0.0).tolist()
    return [dict(zip(order, row)) for row in table]


def _nest_violation(c, h, nest, batch: int) -> np.ndarray:
    """(B,) largest violation of the contact formulation's nesting rows (``nest``: (m, 4) int of outer,
    inner, axis, mode with mode 0 nested, 1 overlapping) for boxes ``c, h`` of shape (B, n, 3)."""
    if not len(nest):
        return np.zeros(batch)
    o, n, a, overlap = nest.T
    co, ho, cn, hn = c[:, o, a], h[:, o, a], c[:, n, a], h[:, n, a]
    lo_o, hi_o, lo_n, hi_n = co - ho, co + ho, cn - hn, cn + hn
    nested = np.maximum(lo_o - lo_n, hi_n - hi_o)
    apart = np.maximum(lo_o - hi_n, lo_n - hi_o)
    return np.where(overlap == 1, apart, nested).max(axis=1)


def _plan(ref: Layout, formulation: str) -> dict:
    """Index arrays of every relation of the reference layout (kept with it: layouts are frozen)."""
    return ref.derived(("refine.violation_plan", formulation), lambda: _make_plan(ref, formulation))


def _make_plan(ref: Layout, formulation: str) -> dict:
    rc, rh = ref.centers, ref.half_sizes
    idx = {name: k for k, name in enumerate(ref.names)}
    plan: dict = {"ground_y": float(np.min(rc[:, 1] - rh[:, 1]))}
    plan["sym_i"] = np.array([idx[s.parts[0]] for s in ref.symmetry], dtype=np.int64)
    plan["sym_j"] = np.array([idx[s.parts[1]] for s in ref.symmetry], dtype=np.int64)
    plan["sym_n"] = np.array([s.normal for s in ref.symmetry]).reshape(-1, 3)
    plan["sym_d"] = np.array([s.offset for s in ref.symmetry])
    groups = ref.equal_length_groups()
    plan["eq_members"] = np.array([idx[p] for g in groups for p in g.parts], dtype=np.int64)
    plan["eq_first"] = np.array([idx[g.parts[0]] for g in groups for _ in g.parts], dtype=np.int64)
    plan["eq_axis"] = np.array([_AX[g.axis] for g in groups for _ in g.parts], dtype=np.int64)
    ground, ei, ej, et, es, ek, nest = [], [], [], [], [], [], []
    nests = nesting(ref) if formulation == "contact" else ()
    for k, edge in enumerate(ref.support):
        j = idx[edge.supported]
        if edge.supporter == GROUND:
            ground.append(j)
            continue
        i = idx[edge.supporter]
        t, s = ref.support_direction(edge)
        ei.append(i), ej.append(j), et.append(t), es.append(s), ek.append(k)
        for a, mode in (nests[k] if nests else ()):
            outer, inner = (j, i) if mode == "supporter_inside" else (i, j)
            nest.append((outer, inner, a, int(mode == "overlap")))
    plan["nest"] = np.array(nest, dtype=np.int64).reshape(-1, 4)
    plan["ground"] = np.array(ground, dtype=np.int64)
    plan["edge_i"], plan["edge_j"] = np.array(ei, dtype=np.int64), np.array(ej, dtype=np.int64)
    plan["edge_t"], plan["edge_s"] = np.array(et, dtype=np.int64), np.array(es, dtype=float)
    plan["edge_depth"] = np.array([ref.support[k].depth or (np.nan, np.nan) for k in ek], dtype=float).reshape(-1, 2)
    plan["edge_other"] = np.arange(3)[None, :] != plan["edge_t"][:, None]
    sj, sa, sb, sx = [], [], [], []
    for j, rows in stable_bounds(ref, formulation).items():
        for axis, low, high in rows:
            sj.append(j), sa.append(low), sb.append(high), sx.append(axis)
    plan["stable_j"], plan["stable_a"] = np.array(sj, dtype=np.int64), np.array(sa, dtype=np.int64)
    plan["stable_b"], plan["stable_axis"] = np.array(sb, dtype=np.int64), np.array(sx, dtype=np.int64)
    fixed = [(idx[name], what == "center", axis) for name, attrs in ref.fixed.items() for attr in attrs
             for what, axes in (fixed_axes(attr),) for axis in axes]  # one entry per held coordinate
    plan["fixed_part"] = np.array([k for k, _, _ in fixed], dtype=np.int64)
    plan["fixed_center"] = np.array([center for _, center, _ in fixed], dtype=bool)
    plan["fixed_axis"] = np.array([axis for _, _, axis in fixed], dtype=np.int64)
    plan["fixed_was"] = np.array([(rc if center else rh)[k, axis] for k, center, axis in fixed], dtype=float)
    return plan


def max_violation(violations: dict[str, float]) -> float:
    """The largest value of a violations dict (0.0 when empty)."""
    return max(violations.values(), default=0.0)
