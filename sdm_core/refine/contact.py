"""The two formulations of the refinement, and what the ``contact`` one reads off the input boxes.

``paper`` is the MIQP of ../shared/REFINEMENT.md, unchanged: a supported part reaches into its
supporter by ``eps`` to ``2 eps`` of its half size, and on the two axes across the support direction
one footprint contains the other (a disjunction, two binaries per edge).

``contact`` (the default) is what real shapes made by people satisfy (docs/refinement.md, "The contact
formulation"):

- **support**: along the support direction the two boxes meet and the supported part ends beyond the
  supporter: in the coordinate ``u = s·x[t]``, ``lo_j <= hi_i <= hi_j``. Touching is admitted and no
  band depth is asked for (``eps`` is not used); a part may pass through its supporter (a stretcher
  through a leg, a through-tenon) but not be swallowed by it.
- **depth ranges** (either formulation): an edge with ``Support.depth = (a, b)`` keeps the overlap of the
  two boxes along the support direction within ``[a q_j, b q_j]`` instead of the formulation's own range
  (``[0, 2 q_j]`` under ``contact``, ``[eps q_j, 2 eps q_j]`` under ``paper``); :func:`depth_ranges`.
- **containment** is not a disjunction: on each axis across the support direction the input says how
  the two footprints relate, and the refinement keeps it. When one interval lies within the other (up
  to :data:`NEST_TOLERANCE` of ``D``), that nesting is kept as a constraint; otherwise (a side-held
  apron, a bracket, a shelf cut into a leg: nested in neither) the two intervals must keep
  overlapping. The problem has no binaries: a convex QP.
- **stable** applies to parts held from below only (by parts, not the floor): a part also held from
  the side or hanging from above owes its stability to those.
"""

from __future__ import annotations

import numpy as np

from .._defaults import REFINE
from ..exceptions import InvalidInputError
from ..structures import GROUND, Layout, SupportKind

__all__ = ["FORMULATIONS", "DEFAULT_FORMULATION", "NEST_TOLERANCE", "check_formulation", "default_depth", "depth_ranges", "nesting",
           "stable_parts", "NEST_MODES"]

FORMULATIONS = ("contact", "paper")
DEFAULT_FORMULATION = REFINE.formulation
NEST_TOLERANCE = 0.005
"""x D: an interval that sticks out of another by at most this counts as nested in it (the analysis's
default contact tolerance, half a percent)."""
NEST_MODES = ("supported_inside", "supporter_inside", "overlap")


def check_formulation(value) -> str:
    if value not in FORMULATIONS:
        raise InvalidInputError(f"`formulation` must be one of {list(FORMULATIONS)}; got {value!r}. 'contact' "
                                "admits touching parts and keeps the input's nesting; 'paper' is the paper's MIQP")
    return value


def depth_ranges(layout: Layout, formulation: str, eps: float) -> np.ndarray:
    """``(E, 2)`` per support edge (layout order): the range ``[a, b]`` its overlap along the support
    direction is kept in, in units of the supported part's half size: the edge's ``depth`` when it has
    one, else ``[0, 2]`` (``contact``) or ``[eps, 2 eps]`` (``paper``). Ground edges get the default
    (they have no overlap row).

    >>> from sdm_core.structures import Box, Part, Support
    >>> a, b = Part("a", "a", Box([0, 0.5, 0], [1, 0.5, 1])), Part("b", "b", Box([0, 1.1, 0], [1, 0.2, 1]))
    >>> layout = Layout([a, b], [Support(GROUND, "a"), Support("a", "b", depth=(0.5, 0.5))])
    >>> depth_ranges(layout, "contact", 0.1).tolist()
    [[0.0, 2.0], [0.5, 0.5]]
    """
    default = default_depth(formulation, eps)
    return np.array([edge.depth or default for edge in layout.support], dtype=float).reshape(-1, 2)


def default_depth(formulation: str, eps: float) -> tuple[float, float]:
    """The formulation's own depth range of an edge without ``Support.depth``: ``contact`` ``[0, 2]``,
    ``paper`` ``[eps, 2 eps]`` (in units of the supported part's half size)."""
    return (0.0, 2.0) if formulation == "contact" else (eps, 2.0 * eps)


def nesting(layout: Layout) -> tuple[tuple[tuple[int, str], ...], ...]:
    """Per support edge (layout order; ``()`` for ground edges): ``(axis, mode)`` on the two axes across
    the support direction, with mode one of :data:`NEST_MODES` read from the input boxes.

    >>> from sdm_core.datasets import make_table_layout
    >>> layout = make_table_layout(0, base="legs", stretchers="none")
    >>> [m for m in nesting(layout) if m][0]
    ((0, 'supporter_inside'), (2, 'supporter_inside'))
    """
    return layout.derived("refine.nesting", lambda: _nesting(layout))


def _nesting(layout: Layout):
    c, h = layout.centers, layout.half_sizes
    lo_all, hi_all = (c - h).min(axis=0), (c + h).max(axis=0)
    tol = NEST_TOLERANCE * float(np.max(hi_all - lo_all))
    index = layout.name_to_index
    out = []
    for edge in layout.support:
        if edge.supporter == GROUND:
            out.append(())
            continue
        i, j = index[edge.supporter], index[edge.supported]
        t, _ = layout.support_direction(edge)
        modes = []
        for a in range(3):
            if a == t:
                continue
            lo_i, hi_i, lo_j, hi_j = c[i, a] - h[i, a], c[i, a] + h[i, a], c[j, a] - h[j, a], c[j, a] + h[j, a]
            j_in_i = max(lo_i - lo_j, hi_j - hi_i)
            i_in_j = max(lo_j - lo_i, hi_i - hi_j)
            if min(j_in_i, i_in_j) > tol:
                modes.append((a, "overlap"))
            else:
                modes.append((a, "supported_inside" if j_in_i <= i_in_j else "supporter_inside"))
        out.append(tuple(modes))
    return tuple(out)


def stable_parts(layout: Layout, formulation: str) -> set[str]:
    """Parts that get the ``stable`` rows: every part supported from below by parts (``paper``); of those,
    only parts with no other kind of support (``contact``)."""
    below, other = set(), set()
    for edge in layout.support:
        if edge.supporter == GROUND:
            other.add(edge.supported)
        elif edge.kind is SupportKind.BELOW:
            below.add(edge.supported)
        else:
            other.add(edge.supported)
    return below if formulation == "paper" else below - other


def stable_bounds(layout: Layout, formulation: str) -> dict[int, tuple[tuple[int, int, int], ...]]:
    """Per part index ``j`` with ``stable`` rows: ``(axis, a, b)`` for axes x and z, with ``a`` the supporter
    with the lowest ``p_a - q_a`` and ``b`` the one with the highest ``p_b + q_b`` in the input (ties: first
    in support order), so that ``p_a - q_a <= p_j <= p_b + q_b``.

    ``paper``: both axes of every part of :func:`stable_parts`. ``contact``: only the axes along which the
    input already holds within :data:`NEST_TOLERANCE` (a back leaning behind its seat, glued, stays so).
    """
    c, h = layout.centers, layout.half_sizes
    index = layout.name_to_index
    keep = stable_parts(layout, formulation)
    below: dict[int, list[int]] = {}
    for edge in layout.support:
        if edge.kind is SupportKind.BELOW and edge.supporter != GROUND and edge.supported in keep:
            below.setdefault(index[edge.supported], []).append(index[edge.supporter])
    tol = NEST_TOLERANCE * float(np.max((c + h).max(axis=0) - (c - h).min(axis=0)))
    out = {}
    for j, supporters in below.items():
        rows = []
        for axis in (0, 2):
            a = min(supporters, key=lambda i: (c[i, axis] - h[i, axis], supporters.index(i)))
            b = max(supporters, key=lambda i: (c[i, axis] + h[i, axis], -supporters.index(i)))
            held = c[a, axis] - h[a, axis] - tol <= c[j, axis] <= c[b, axis] + h[b, axis] + tol
            if formulation == "paper" or held:
                rows.append((axis, a, b))
        if rows:
            out[j] = tuple(rows)
    return out
