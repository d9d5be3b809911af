"""Equal-length groups from the support graph, kept only where the lengths really agree."""

from __future__ import annotations

import numpy as np

from .._validation import check_open_interval
from ..structures import EqualLength, Layout

__all__ = ["measured_equal_length_groups"]


def measured_equal_length_groups(layout: Layout, *, tolerance: float = 0.05) -> tuple[EqualLength, ...]:
    """docs/refinement.md's derived groups, split where the members' lengths along the axis disagree.

    Not :meth:`Layout.equal_length_groups` (the groups the refinement uses: the explicit ones, else the
    rule's): this measures the boxes and keeps only groups whose lengths agree; the analysis stores its
    result as the layout's explicit groups.

    The rule's groups (parts sharing a supporter and a supported part in the same direction, ground
    included) are sorted by half size along their axis and cut wherever two neighbours differ by more
    than `tolerance` times the larger; pieces of two or more members are kept. On real shapes parts can
    share a supporter and a supported part and still differ in length (a short leg under a drawer).

    Parameters
    ----------
    layout : Layout
        Its explicit `equal_length` is ignored: groups are always derived here.
    tolerance : float, default=0.05

    Examples
    --------
    >>> from sdm_core.datasets import make_table_layout
    >>> [g.parts for g in measured_equal_length_groups(make_table_layout(0, base="legs", stretchers="none"))]
    [('leg_front_left', 'leg_front_right', 'leg_back_left', 'leg_back_right')]
    """
    tolerance = check_open_interval(tolerance, "tolerance", 0.0, 1.0)
    derived = layout.replace(equal_length=None).equal_length_groups()
    out = []
    for group in derived:
        t = "xyz".index(group.axis)
        lengths = np.array([layout.part(name).half_size[t] for name in group.parts])
        order = np.argsort(lengths, kind="stable")
        piece = [order[0]]
        pieces = []
        for k in order[1:]:
            if lengths[k] - lengths[piece[-1]] > tolerance * lengths[k]:
                pieces.append(piece)
                piece = [k]
            else:
                piece.append(k)
        pieces.append(piece)
        for piece in pieces:
            if len(piece) >= 2:
                out.append(EqualLength(tuple(group.parts[k] for k in sorted(piece)), group.axis))
    return tuple(out)
