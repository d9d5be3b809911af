"""The direction of a contact, read from where the two parts lie relative to each other along each axis.

A support edge along axis ``t`` holds, under the refinement's contact formulation
(docs/refinement.md), when the two boxes meet along ``t`` and, in the order of their centers, the
supported part ends beyond its supporter (in the supporter's direction ``u``, ``lo_supported <=
hi_supporter <= hi_supported`` within the contact tolerance). Along an axis where each box would
swallow the other, whichever supports, that axis cannot carry the support; where only one orientation
holds (a stretcher through a leg is held by the leg, not the reverse) the reading says which. Of the axes that can, the one where the boxes overlap least, relative to the shorter of the
two, is the side by side direction: a seat resting on a leg meets it at a face along y while the leg
lies within the seat's footprint along x and z; an apron butting against a leg touches it along x
while it lies within the leg's height along y.

Axes where the two are staggered (neither interval contains the other) come first; only when every
axis nests (a stretcher passing through a leg: the leg within it along its length, it within the leg
across) are the nested axes candidates. Axes whose overlap ratios differ by less than
:data:`AMBIGUITY` are equally plausible (a stretcher
whose end is inserted into a leg, a shelf cut into a leg's corner, an arm set into the seat's side):
the axis along which the two parts lie furthest apart wins, their centers' distance over the sum of
their half sizes (1 for boxes side by side, 0 for boxes centred on each other): where each part lies
relative to the other. The surface normals of the contact region are reported beside it: they face
the joint's faces, but the side faces of an inserted part outweigh its end. The reading keeps this
evidence for the report, and the category's support table may still orient the contact.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["ContactReading", "read_contact", "AMBIGUITY", "NEST_FRACTION"]

NEST_FRACTION = 0.05
"""An interval counts as inside another when it sticks out by at most this share of the shorter one (and
the contact tolerance): the relative tolerance of equal lengths."""
AMBIGUITY = 0.25
"""Overlap ratios (the intervals' intersection along an axis over the shorter part's length there) closer
than this are a tie."""


@dataclass(frozen=True)
class ContactReading:
    """Evidence for the direction of one contact.

    Attributes
    ----------
    axis : int or None
        The axis the support runs along (0, 1, 2), None when no axis can carry it.
    ratios : (3,) float
        Overlap along each axis over the shorter part's length there; nan where the boxes do not come
        one after the other.
    ambiguous : tuple of int
        The candidate axes within :data:`AMBIGUITY` of the best (one entry when clear).
    weights : (3,) float
        Mean absolute normal of the contact region per axis (evidence for the report).
    offsets : (3,) float
        Distance of the two centers along each axis over the sum of the half sizes there: 1 for boxes
        side by side, 0 for boxes centred on each other.
    orders : (3, 2) bool
        Per axis, whether the part with the lower center along it may support the other (column 0) and
        whether the one with the higher center may (column 1), under the contact formulation.
    why : str
        How the axis was chosen (or why none could be).
    """

    axis: int | None
    ratios: np.ndarray
    ambiguous: tuple[int, ...]
    weights: np.ndarray
    offsets: np.ndarray
    orders: np.ndarray
    why: str

    def allows(self, t: int, supporter_center: float, supported_center: float) -> bool:
        """Whether a support along axis `t` from the part centred at `supporter_center` holds."""
        return bool(self.orders[t, 0] if supporter_center < supported_center else self.orders[t, 1])

    def decided(self, by: str) -> ContactReading:
        return replace(self, why=f"{self.why}; decided by {by}")

    def describe(self) -> str:
        ratios = ", ".join(f"{'xyz'[t]} {r:.2f}" for t, r in enumerate(self.ratios) if np.isfinite(r))
        offsets = ", ".join(f"{'xyz'[t]} {r:.2f}" for t, r in enumerate(self.offsets))
        normals = ", ".join(f"{'xyz'[t]} {r:.2f}" for t, r in enumerate(self.weights))
        return f"overlap ratios {ratios or 'none'}; offsets {offsets}; normals {normals}; {self.why}"


def _nested(lo_a, hi_a, lo_b, hi_b, tol) -> bool:
    return (lo_a <= lo_b + tol and hi_b <= hi_a + tol) or (lo_b <= lo_a + tol and hi_a <= hi_b + tol)


def read_contact(box_a, box_b, weights, tol: float) -> ContactReading:
    """The reading of a contact between boxes ``(center, half_size)`` `box_a` and `box_b` (module docstring).

    >>> leg = (np.array([0.0, 0.4, 0.0]), np.array([0.05, 0.4, 0.05]))
    >>> apron = (np.array([0.3, 0.75, 0.0]), np.array([0.25, 0.05, 0.02]))
    >>> reading = read_contact(leg, apron, np.array([1.0, 0.0, 0.0]), 1e-3)
    >>> "xyz"[reading.axis], [round(float(r), 2) for r in reading.ratios]
    ('x', [0.0, 1.0, nan])
    """
    (ca, ha), (cb, hb) = box_a, box_b
    ratios = np.full(3, np.nan)
    orders = np.zeros((3, 2), dtype=bool)
    offsets = np.abs(ca - cb) / np.maximum(ha + hb, 1e-300)
    for t in range(3):
        if ca[t] == cb[t]:
            continue  # neither comes first: the side is undefined
        (cf, hf), (cs, hs) = ((ca[t], ha[t]), (cb[t], hb[t])) if ca[t] < cb[t] else ((cb[t], hb[t]), (ca[t], ha[t]))
        lo_f, hi_f, lo_s, hi_s = cf - hf, cf + hf, cs - hs, cs + hs
        # the supporter comes first along its own direction: the first supports the second when the
        # second ends beyond it, the second supports the first when the first starts before it
        orders[t] = (lo_s <= hi_f + tol and hi_f <= hi_s + tol, lo_s <= hi_f + tol and lo_f <= lo_s + tol)
        if orders[t].any():
            ratios[t] = max(min(hi_f, hi_s) - max(lo_f, lo_s), 0.0) / max(2.0 * min(hf, hs), 1e-300)
    valid = np.flatnonzero(np.isfinite(ratios))
    # axes where one interval contains the other (a through-joint, a part within the other's height) are
    # candidates only when no axis has the two staggered
    # (nested up to the contact tolerance, and at most NEST_FRACTION of the shorter length: two thin panels
    # a few millimetres apart are staggered)
    staggered = [t for t in valid if not _nested(ca[t] - ha[t], ca[t] + ha[t], cb[t] - hb[t], cb[t] + hb[t],
                                                 min(tol, NEST_FRACTION * 2.0 * min(ha[t], hb[t])))]
    valid = np.array(staggered or valid, dtype=int)
    weights = np.asarray(weights, dtype=float)
    if not len(valid):
        return ContactReading(None, ratios, (), weights, offsets, orders, "the boxes nest along every axis (one part "
                              "inside the other): no direction in which one follows the other")
    best = float(ratios[valid].min())
    ambiguous = tuple(int(t) for t in valid if ratios[t] <= best + AMBIGUITY)
    if len(ambiguous) == 1:
        return ContactReading(ambiguous[0], ratios, ambiguous, weights, offsets, orders, "the least overlapping axis")
    axis = max(ambiguous, key=lambda t: offsets[t])
    return ContactReading(axis, ratios, ambiguous, weights, offsets, orders,
                          f"axes {', '.join('xyz'[t] for t in ambiguous)} overlap alike; the parts lie furthest "
                          f"apart along {'xyz'[axis]}")
