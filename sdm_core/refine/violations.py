"""Constraint violations measured on the boxes themselves, independently of the formulation.

This is the check every result passes before it is called optimal: it reads the layout's boxes and its
relations and evaluates each family of docs/refinement.md directly, in the user's units, under either
formulation (:mod:`sdm_core.refine.contact`).
"""

from __future__ import annotations

import numpy as np

from ..structures import GROUND, Layout
from .contact import DEFAULT_FORMULATION, check_formulation, nesting, stable_bounds

__all__ = ["compute_violations", "max_violation"]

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
    c, h = layout.centers, layout.half_sizes
    plan = _plan(ref, formulation)
    if ground_y is None:
        ground_y = plan["ground_y"]
    out = dict.fromkeys(("symmetry", "equal_length", "support", "ground", "containment", "stable", "fixed"), 0.0)
    if len(plan["sym_i"]):
        i, j, n, d = plan["sym_i"], plan["sym_j"], plan["sym_n"], plan["sym_d"]
        diff = c[i] - c[j]
        mid = np.abs(np.einsum("kd,kd->k", (c[i] + c[j]) / 2.0, n) + d)
        perp = np.linalg.norm(diff - np.einsum("kd,kd->k", diff, n)[:, None] * n, axis=1)
        size = np.abs(h[i] - h[j]).max(axis=1)
        out["symmetry"] = float(max(mid.max(), perp.max(), size.max()))
    for members, t in plan["groups"]:
        values = h[members, t]
        out["equal_length"] = max(out["equal_length"], float(np.max(np.abs(values - values[0]))))
    if len(plan["ground"]):
        g = plan["ground"]
        out["ground"] = float(np.max(np.abs(c[g, 1] - h[g, 1] - ground_y)))
    if len(plan["edge_i"]):
        i, j, t, s = plan["edge_i"], plan["edge_j"], plan["edge_t"], plan["edge_s"]
        if formulation == "contact":  # in u = s x[t]: lo_j <= hi_i <= hi_j
            u_i, u_j = s * c[i, t], s * c[j, t]
            hi_i, lo_j, hi_j = u_i + h[i, t], u_j - h[j, t], u_j + h[j, t]
            out["support"] = float(np.max(np.maximum(lo_j - hi_i, hi_i - hi_j)))
            out["containment"] = _nest_violation(c, h, plan["nest"])
        else:
            depth = s * ((c[i, t] + s * h[i, t]) - (c[j, t] - s * h[j, t]))
            out["support"] = float(np.max(np.maximum(eps * h[j, t] - depth, depth - 2.0 * eps * h[j, t])))
    if len(plan["edge_i"]) and formulation == "paper":
        i, j = plan["edge_i"], plan["edge_j"]
        other = plan["edge_other"]  # (E, 3) bool: the two axes orthogonal to t
        lo_i, hi_i, lo_j, hi_j = c[i] - h[i], c[i] + h[i], c[j] - h[j], c[j] + h[j]
        i_in_j = np.where(other, np.maximum(lo_j - lo_i, hi_i - hi_j), -np.inf).max(axis=1)
        j_in_i = np.where(other, np.maximum(lo_i - lo_j, hi_j - hi_i), -np.inf).max(axis=1)
        out["containment"] = float(np.max(np.minimum(i_in_j, j_in_i)))
    if len(plan["stable_j"]):
        j, a, b, axis = plan["stable_j"], plan["stable_a"], plan["stable_b"], plan["stable_axis"]
        low = (c[a, axis] - h[a, axis]) - c[j, axis]
        high = c[j, axis] - (c[b, axis] + h[b, axis])
        out["stable"] = float(max(low.max(), high.max()))
    rc, rh = ref.centers, ref.half_sizes
    for i, attr in plan["fixed"]:
        now, was = (c[i], rc[i]) if attr == "center" else (h[i], rh[i])
        out["fixed"] = max(out["fixed"], float(np.max(np.abs(now - was))))
    return {k: max(0.0, v) for k, v in out.items()}


def _nest_violation(c, h, nest) -> float:
    """Largest violation of the contact formulation's nesting rows (``nest``: (m, 4) int of outer, inner,
    axis, mode with mode 0 nested, 1 overlapping)."""
    if not len(nest):
        return 0.0
    o, n, a, overlap = nest.T
    lo_o, hi_o, lo_n, hi_n = c[o, a] - h[o, a], c[o, a] + h[o, a], c[n, a] - h[n, a], c[n, a] + h[n, a]
    nested = np.maximum(lo_o - lo_n, hi_n - hi_o)
    apart = np.maximum(lo_o - hi_n, lo_n - hi_o)
    return float(np.max(np.where(overlap == 1, apart, nested)))


def _plan(ref: Layout, formulation: str) -> dict:
    """Index arrays of every relation of the reference layout (cached on it: layouts are frozen)."""
    cached = ref.__dict__.get(f"_violation_plan_{formulation}")
    if cached is not None:
        return cached
    rc, rh = ref.centers, ref.half_sizes
    idx = {name: k for k, name in enumerate(ref.names)}
    plan: dict = {"ground_y": float(np.min(rc[:, 1] - rh[:, 1]))}
    plan["sym_i"] = np.array([idx[s.parts[0]] for s in ref.symmetry], dtype=np.int64)
    plan["sym_j"] = np.array([idx[s.parts[1]] for s in ref.symmetry], dtype=np.int64)
    plan["sym_n"] = np.array([s.normal for s in ref.symmetry]).reshape(-1, 3)
    plan["sym_d"] = np.array([s.offset for s in ref.symmetry])
    plan["groups"] = [(np.array([idx[p] for p in g.parts]), _AX[g.axis]) for g in ref.equal_length_groups()]
    ground, ei, ej, et, es, nest = [], [], [], [], [], []
    nests = nesting(ref) if formulation == "contact" else ()
    for k, edge in enumerate(ref.support):
        j = idx[edge.supported]
        if edge.supporter == GROUND:
            ground.append(j)
            continue
        i = idx[edge.supporter]
        t, s = ref.support_direction(edge)
        ei.append(i), ej.append(j), et.append(t), es.append(s)
        for a, mode in (nests[k] if nests else ()):
            outer, inner = (j, i) if mode == "supporter_inside" else (i, j)
            nest.append((outer, inner, a, int(mode == "overlap")))
    plan["nest"] = np.array(nest, dtype=np.int64).reshape(-1, 4)
    plan["ground"] = np.array(ground, dtype=np.int64)
    plan["edge_i"], plan["edge_j"] = np.array(ei, dtype=np.int64), np.array(ej, dtype=np.int64)
    plan["edge_t"], plan["edge_s"] = np.array(et, dtype=np.int64), np.array(es, dtype=float)
    plan["edge_other"] = np.arange(3)[None, :] != plan["edge_t"][:, None]
    sj, sa, sb, sx = [], [], [], []
    for j, rows in stable_bounds(ref, formulation).items():
        for axis, low, high in rows:
            sj.append(j), sa.append(low), sb.append(high), sx.append(axis)
    plan["stable_j"], plan["stable_a"] = np.array(sj, dtype=np.int64), np.array(sa, dtype=np.int64)
    plan["stable_b"], plan["stable_axis"] = np.array(sb, dtype=np.int64), np.array(sx, dtype=np.int64)
    plan["fixed"] = [(idx[name], attr) for name, attrs in ref.fixed.items() for attr in attrs]
    object.__setattr__(ref, f"_violation_plan_{formulation}", plan)
    return plan


def max_violation(violations: dict[str, float]) -> float:
    """The largest value of a violations dict (0.0 when empty)."""
    return max(violations.values(), default=0.0)
