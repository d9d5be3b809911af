"""Constraint violations measured on the boxes themselves, independently of the formulation.

This is the check every result passes before it is called optimal: it reads the layout's boxes and its
relations and evaluates each family of REFINEMENT.md directly, in the user's units.
"""

from __future__ import annotations

import numpy as np

from ..structures import GROUND, Layout, SupportKind

__all__ = ["compute_violations", "max_violation"]

_AX = {"x": 0, "y": 1, "z": 2}


def compute_violations(layout: Layout, *, eps: float = 0.1, ground_y: float | None = None,
                       reference: Layout | None = None) -> dict[str, float]:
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
        the values of ``fixed`` entries and the default floor. Default: `layout` itself.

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
    >>> compute_violations(perturb(make_chair_layout(0), 1))["ground"] > 0
    True
    """
    ref = layout if reference is None else reference
    c, h = layout.centers, layout.half_sizes
    rc, rh = ref.centers, ref.half_sizes
    if ground_y is None:
        ground_y = float(np.min(rc[:, 1] - rh[:, 1]))
    idx = {name: k for k, name in enumerate(layout.names)}
    out = dict.fromkeys(("symmetry", "equal_length", "support", "ground", "containment", "stable", "fixed"), 0.0)

    def worse(family, value):
        out[family] = max(out[family], float(value))

    for sym in layout.symmetry:
        i, j = idx[sym.parts[0]], idx[sym.parts[1]]
        n = sym.normal
        diff = c[i] - c[j]
        worse("symmetry", abs((c[i] + c[j]) @ n / 2.0 + sym.offset))
        worse("symmetry", np.linalg.norm(diff - (diff @ n) * n))
        worse("symmetry", np.max(np.abs(h[i] - h[j])))
    for group in layout.equal_length_groups():
        t = _AX[group.axis]
        values = h[[idx[p] for p in group.parts], t]
        worse("equal_length", np.max(np.abs(values - values[0])))  # rows q_k[t] = q_g0[t]
    below: dict[int, list[int]] = {}
    for edge in layout.support:
        j = idx[edge.supported]
        if edge.supporter == GROUND:
            worse("ground", abs(c[j, 1] - h[j, 1] - ground_y))
            continue
        i = idx[edge.supporter]
        t, s = ref.support_direction(edge)
        depth = s * ((c[i, t] + s * h[i, t]) - (c[j, t] - s * h[j, t]))
        worse("support", max(eps * h[j, t] - depth, depth - 2.0 * eps * h[j, t]))
        other = [a for a in range(3) if a != t]
        lo_i, hi_i = c[i, other] - h[i, other], c[i, other] + h[i, other]
        lo_j, hi_j = c[j, other] - h[j, other], c[j, other] + h[j, other]
        i_in_j = max(np.max(lo_j - lo_i), np.max(hi_i - hi_j))
        j_in_i = max(np.max(lo_i - lo_j), np.max(hi_j - hi_i))
        worse("containment", min(i_in_j, j_in_i))
        if edge.kind is SupportKind.BELOW:
            below.setdefault(j, []).append(i)
    for j, supporters in below.items():
        for a in (0, 2):
            low = min(supporters, key=lambda i: (rc[i, a] - rh[i, a], supporters.index(i)))
            high = max(supporters, key=lambda i: (rc[i, a] + rh[i, a], -supporters.index(i)))
            worse("stable", (c[low, a] - h[low, a]) - c[j, a])
            worse("stable", c[j, a] - (c[high, a] + h[high, a]))
    for name, attrs in ref.fixed.items():
        i = idx[name]
        for attr in attrs:
            now, was = (c[i], rc[i]) if attr == "center" else (h[i], rh[i])
            worse("fixed", np.max(np.abs(now - was)))
    return {k: max(0.0, v) for k, v in out.items()}


def max_violation(violations: dict[str, float]) -> float:
    """The largest value of a violations dict (0.0 when empty)."""
    return max(violations.values(), default=0.0)
