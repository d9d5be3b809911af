"""Every tolerance of the refiner in one place (docs/refinement.md, "Tolerances").

Lengths are in normalized units (multiples of the input's largest side D) unless marked "x D" (user
units scaled by D); objectives in normalized units are multiples of D^2.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Tolerances", "TOL"]


@dataclass(frozen=True)
class Tolerances:
    verify: float = 1e-6
    """x D: largest violation on the returned boxes for ``optimal`` (else ``error``)."""
    feasibility: float = 1e-9
    """A node QP's rows, a satisfied containment edge, the LP's slack before a node is pruned."""
    rank: float = 1e-10
    """Relative pivot of the pivoted QR below which an equality row is dependent."""
    prune: float = 1e-10
    """Relative: a node no better than the incumbent by this much is pruned."""
    naming: float = 1e-9
    """x D: a branch or a variable bound counts as holding / active within this."""
    collapse: float = 1e-12
    """x D: a half size at most this is written as 0 (collapsed)."""
    zero_gap: float = 1e-14
    """A gap (objective - bound) at most this is 0."""
    big_m_floor: float = 1e-9
    """Smallest big-M of a containment row."""
    highs_accept: float = 1e-7
    """A HiGHS QP point (the last resort at a node) is accepted within this."""
    sparse_qp: float = 1e-10
    """PIQP's absolute and relative accuracy for node QPs of large layouts."""
    milp_gap: float = 1e-9
    """Relative gap at which ``milp`` stops with ``optimal``."""
    milp_converged: float = 1e-7
    """Relative gap left by HiGHS's own tolerance under which a repeated master assignment is convergence."""
    certified_gap: float = 1e-7
    """A general solver's gap-limit stop is ``optimal`` only within this of its best point."""


TOL = Tolerances()
"""The tolerances in use."""
