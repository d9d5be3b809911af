"""The direction of a contact, read from where the two parts lie relative to each other along each axis.

A support edge along axis ``t`` holds, under the refinement's contact formulation
(docs/refinement.md), when the two boxes come one after the other along ``t``: in the order of their
centers, ``lo_first <= lo_second <= hi_first <= hi_second`` (within the contact tolerance). Along an
axis where one box contains the other (a stretcher's end inserted into a leg, seen across the
stretcher) no such order exists: that axis cannot carry the support. Of the axes that can, the one
where the boxes interpenetrate least, relative to the shorter of the two, is the side by side
direction: a seat resting on a leg overlaps it by a fraction of the seat's thickness along y, an apron
butting against a leg touches it along x while it lies inside the leg's height along y.

Two axes whose overlap ratios differ by less than :data:`AMBIGUITY` are equally plausible: the
surface normals of the contact region (which faces meet), or the category's support table, decide;
the reading keeps this evidence for the report.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["ContactReading", "read_contact", "AMBIGUITY"]

AMBIGUITY = 0.25
"""Overlap ratios (overlap along an axis over the shorter part's length there) closer than this are a tie."""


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
        Mean absolute normal of the contact region per axis.
    why : str
        How the axis was chosen (or why none could be).
    """

    axis: int | None
    ratios: np.ndarray
    ambiguous: tuple[int, ...]
    weights: np.ndarray
    why: str

    def decided(self, by: str) -> ContactReading:
        return replace(self, why=f"{self.why}; decided by {by}")

    def describe(self) -> str:
        ratios = ", ".join(f"{'xyz'[t]} {r:.2f}" for t, r in enumerate(self.ratios) if np.isfinite(r))
        return f"overlap ratios {ratios or 'none'}; {self.why}"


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
    for t in range(3):
        if ca[t] == cb[t]:
            continue  # neither comes first: the side is undefined
        (cf, hf), (cs, hs) = ((ca[t], ha[t]), (cb[t], hb[t])) if ca[t] < cb[t] else ((cb[t], hb[t]), (ca[t], ha[t]))
        lo_f, hi_f, lo_s, hi_s = cf - hf, cf + hf, cs - hs, cs + hs
        if lo_f <= lo_s + tol and hi_f <= hi_s + tol and lo_s <= hi_f + tol:
            ratios[t] = max(hi_f - lo_s, 0.0) / max(2.0 * min(hf, hs), 1e-300)
    valid = np.flatnonzero(np.isfinite(ratios))
    weights = np.asarray(weights, dtype=float)
    if not len(valid):
        return ContactReading(None, ratios, (), weights, "the boxes nest along every axis (one part inside "
                              "the other): no direction in which one follows the other")
    best = float(ratios[valid].min())
    ambiguous = tuple(int(t) for t in valid if ratios[t] <= best + AMBIGUITY)
    if len(ambiguous) == 1:
        return ContactReading(ambiguous[0], ratios, ambiguous, weights, "the least overlapping axis")
    axis = max(ambiguous, key=lambda t: weights[t])
    return ContactReading(axis, ratios, ambiguous, weights,
                          f"axes {', '.join('xyz'[t] for t in ambiguous)} overlap alike; the contact's normals "
                          f"face {'xyz'[axis]} most")
