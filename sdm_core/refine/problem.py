"""The refinement problem of docs/refinement.md as solver-free arrays (numpy + scipy.sparse).

`build_problem` turns a layout into a :class:`RefinementProblem`; it imports no solver. Every backend
reads the same arrays. Coordinates are normalized for conditioning: a center becomes
``(p - origin) / scale`` and a half size ``q / scale`` with ``origin`` the low corner of the input's
bounding box and ``scale = D`` its largest side, so every number is of order 1; the objective in the
user's units is ``scale**2`` times the normalized one (:meth:`RefinementProblem.objective`).

Variables (normalized), in this order: for each part ``i`` its center ``p'_i`` (3) then its half size
``q'_i`` (3), so part ``i`` owns columns ``6i .. 6i+5``; then two binaries ``delta_1, delta_2`` per
containment edge. Rows:

- ``A_eq v = b_eq``: symmetry (midpoint, two in-plane differences, three sizes), equal_length, ground
  and fixed rows;
- ``A_ub v <= b_ub``: the support band (two rows per part-to-part edge) and stable (two per axis x, z per
  part supported from below by parts);
- containment blocks: ``A_cont v <= big_m * delta`` with, per edge, four rows for branch 0 (``delta_1``:
  the supporter inside the supported part) and four for branch 1 (``delta_2``: the supported part
  inside the supporter), and ``delta_1 + delta_2 <= 1``. ``big_m`` is computed per row as the largest
  value the row can take inside the variable bounds (never a magic constant).

Every row carries the index of its relation (:attr:`RefinementProblem.relations`), so violations,
conflicts and reports speak of families and part names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
import scipy.sparse as sp

from .._defaults import REFINE
from .._validation import check_nonnegative, check_open_interval, check_positive
from ..exceptions import InvalidInputError, LayoutError
from ..structures import GROUND, Layout, SupportKind, fixed_axes
from .contact import DEFAULT_FORMULATION, NEST_MODES, check_formulation, depth_ranges, nesting, stable_bounds
from .tolerances import TOL

__all__ = ["ProblemKind", "Relation", "ContainmentEdge", "RefinementProblem", "StructureCache", "STRUCTURES",
           "build_problem", "FAMILIES"]

FAMILIES = ("symmetry", "equal_length", "support", "ground", "containment", "stable", "fixed")
"""Constraint family names, as used in violations, conflicts and reports."""


class ProblemKind(str, Enum):
    QP = "QP"  # no containment edge: a convex QP
    MIQP = "MIQP"


@dataclass(frozen=True)
class Relation:
    """One relation the problem encodes: its family, a key into the layout, and the parts involved.

    ``key`` is the index in the layout's ``support``/``symmetry`` list or in
    ``layout.equal_length_groups()``, the part index for ``stable``, and ``(part index, attribute)``
    for ``fixed``. ``detail`` is what the relation asks beyond its family (a support edge's depth range).
    """

    family: str
    key: object
    parts: tuple[str, ...]
    detail: str = ""

    def describe(self) -> str:
        if self.family in ("support", "containment", "ground"):
            return f"{self.family} {self.parts[0]} -> {self.parts[1]}" + (f" ({self.detail})" if self.detail else "")
        if self.family == "symmetry":
            return f"symmetry {self.parts[0]} <-> {self.parts[1]}"
        if self.family == "fixed":
            return f"fixed {self.parts[0]}.{self.key[1]}"
        if self.family == "stable":
            return f"stable {self.parts[0]} on {', '.join(self.parts[1:])}"
        return f"{self.family} {', '.join(self.parts)}"


@dataclass(frozen=True)
class ContainmentEdge:
    """A part-to-part support edge: supporter `i`, supported `j`, axis `t`, sign `s`, layout index."""

    i: int
    j: int
    t: int
    s: int
    support_index: int


@dataclass(frozen=True, eq=False)
class RefinementProblem:
    """Solver-free arrays of one refinement (see the module docstring for the layout of variables/rows).

    Attributes
    ----------
    layout : Layout
    alpha, eps, ground_y, bound_pad : float
        The parameters it was built with (``ground_y`` in user units).
    origin : (3,) float
    scale : float
    x0 : (6n,) float
        The input boxes, normalized (the objective's target).
    weights : (6n,) float
        1 for centers, `alpha` for half sizes: objective ``sum(weights * (v - x0)**2)``.
    lb, ub : (6n,) float
        Variable bounds (normalized).
    A_eq, b_eq, eq_relation : csr (m_eq, 6n), (m_eq,), (m_eq,) int
    A_ub, b_ub, ub_relation : csr (m_ub, 6n), (m_ub,), (m_ub,) int
    A_cont, big_m : csr (8E, 6n), (8E,)
        Containment rows ``A_cont v <= big_m * delta``; row ``8e + 4b + k`` belongs to edge ``e``,
        branch ``b``.
    edges : tuple of ContainmentEdge
    relations : tuple of Relation
    cont_relation : (E,) int
        Relation index of each edge's containment.
    formulation : str
        ``"contact"`` or ``"paper"`` (:mod:`sdm_core.refine.contact`); a ``contact`` problem has no
        containment edges: its nesting and support rows are in ``A_ub``.
    """

    layout: Layout
    alpha: float
    eps: float
    ground_y: float
    bound_pad: float
    origin: np.ndarray
    scale: float
    x0: np.ndarray
    weights: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    A_eq: sp.csr_array
    b_eq: np.ndarray
    eq_relation: np.ndarray
    A_ub: sp.csr_array
    b_ub: np.ndarray
    ub_relation: np.ndarray
    A_cont: sp.csr_array
    big_m: np.ndarray
    edges: tuple[ContainmentEdge, ...]
    relations: tuple[Relation, ...]
    cont_relation: np.ndarray
    formulation: str = DEFAULT_FORMULATION
    structure: dict = field(default_factory=dict, repr=False)  # shared by problems of one structure (read-only)

    # -- sizes ----------------------------------------------------------------------------------------
    @property
    def n_parts(self) -> int:
        return self.layout.n_parts

    @property
    def n_continuous(self) -> int:
        return 6 * self.layout.n_parts

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @property
    def n_binary(self) -> int:
        return 2 * len(self.edges)

    @property
    def n_variables(self) -> int:
        return self.n_continuous + self.n_binary

    @property
    def kind(self) -> ProblemKind:
        return ProblemKind.MIQP if self.edges else ProblemKind.QP

    @property
    def integer(self) -> np.ndarray:
        """(n_variables,) bool: the integer mask (CasADi's ``discrete``)."""
        mask = np.zeros(self.n_variables, dtype=bool)
        mask[self.n_continuous:] = True
        return mask

    # -- objective ------------------------------------------------------------------------------------
    def normalized_objective(self, v) -> float:
        v = np.asarray(v, dtype=float)[: self.n_continuous]
        return float(np.sum(self.weights * (v - self.x0) ** 2))

    def objective(self, v) -> float:
        """The objective of docs/refinement.md in the user's units for normalized continuous values `v`."""
        return self.normalized_objective(v) * self.scale**2

    # -- mapping --------------------------------------------------------------------------------------
    def to_boxes(self, v) -> tuple[np.ndarray, np.ndarray]:
        """(centers, half_sizes), (n, 3) each in the user's units, from normalized values `v`."""
        x = np.asarray(v, dtype=float)[: self.n_continuous].reshape(-1, 6)
        return x[:, :3] * self.scale + self.origin, x[:, 3:] * self.scale

    def from_boxes(self, centers, half_sizes) -> np.ndarray:
        """Normalized continuous values of boxes in the user's units."""
        c = (np.asarray(centers, dtype=float) - self.origin) / self.scale
        h = np.asarray(half_sizes, dtype=float) / self.scale
        return np.hstack([c, h]).ravel()

    def branch_rows(self, e: int, b: int) -> slice:
        """Rows of `A_cont` of edge `e`, branch `b` (0: supporter inside, 1: supported inside)."""
        return slice(8 * e + 4 * b, 8 * e + 4 * b + 4)

    def decided_rows(self, branches) -> np.ndarray:
        """Indices of the `A_cont` rows that `branches` enforce (one entry per edge: 0, 1, or -1 undecided)."""
        branches = np.asarray(branches, dtype=np.int64)
        edges = np.flatnonzero(branches >= 0)
        return ((8 * edges + 4 * branches[edges])[:, None] + np.arange(4)).ravel()

    def containment_violation(self, v) -> np.ndarray:
        """(E, 2) float: for each edge and branch, the largest violation of its rows (<= 0 holds)."""
        if not self.edges:
            return np.zeros((0, 2))
        dense = self.structure.get("cont_dense") if self.structure is not None else None
        r = (self.A_cont if dense is None else dense) @ np.asarray(v, dtype=float)[: self.n_continuous]
        return r.reshape(-1, 2, 4).max(axis=2)

    def describe(self) -> str:
        return (f"{self.kind.value}: {self.n_parts} parts, {self.n_continuous} continuous + {self.n_binary} "
                f"binary variables, {self.A_eq.shape[0]} equalities, {self.A_ub.shape[0]} inequalities, "
                f"{self.n_edges} containment edges")


class _RowBlocks:
    """Sparse rows gathered a family at a time: blocks of ``k`` rows of ``w`` (column, value) entries each,
    with a right-hand side, a relation index and how the right-hand side follows from the data, plus an
    order key per row (rows come out sorted by it, stably). No row repeats a column. Values, right-hand
    sides, relations, keys and recipes may be anything that broadcasts to the block."""

    def __init__(self):
        self.blocks: list[tuple] = []
        self.rows = self.entries = 0

    def add(self, key, cols, vals, rhs, rel, recipe=(0, 0)) -> None:
        cols = np.asarray(cols, dtype=np.int64)
        if cols.size:
            self.blocks.append((key, cols, vals, rhs, rel, recipe))
            self.rows += cols.shape[0]
            self.entries += cols.size

    def build(self, n: int):
        """(A csr (m, n), rhs (m,), relation (m,), recipe (m, 2))."""
        m = self.rows
        keys, widths = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
        rhs, rel, recipe = np.empty(m), np.empty(m, dtype=np.int64), np.empty((m, 2), dtype=np.int64)
        cols, vals = np.empty(self.entries, dtype=np.int64), np.empty(self.entries)
        r = e = 0
        for key, c, v, b, rr, rec in self.blocks:  # broadcasting assignments: a few microseconds per block
            k, w = c.shape
            keys[r:r + k], widths[r:r + k], rhs[r:r + k], rel[r:r + k], recipe[r:r + k] = key, w, b, rr, rec
            cols[e:e + k * w] = c.ravel()
            vals[e:e + k * w].reshape(k, w)[...] = v
            r, e = r + k, e + k * w
        indptr = np.zeros(m + 1, dtype=np.int64)
        perm = np.argsort(keys, kind="stable")
        if (perm != np.arange(m)).any():
            starts = np.cumsum(widths) - widths
            w = widths[perm]
            np.cumsum(w, out=indptr[1:])
            take = np.repeat(starts[perm] - indptr[:-1], w) + np.arange(indptr[-1])
            cols, vals, rhs, rel, recipe = cols[take], vals[take], rhs[perm], rel[perm], recipe[perm]
        else:
            np.cumsum(widths, out=indptr[1:])
        A = sp.csr_array((vals, cols, indptr), shape=(m, n))
        A.sort_indices()
        return A, rhs, rel, recipe


_SYM, _GROUND, _FIXED = 1, 2, 3
MAX_ALPHA = 1e6
"""Largest size weight: at 1e16 the reduced Hessian already loses its positive definiteness in floating point."""

class StructureCache:
    """Problem structures shared by layouts of one structure: the matrices that depend only on part
    names, relations, side signs, stable supporters and `eps`, and the QP factorizations computed on
    them (by :mod:`sdm_core.refine.qp`, per `alpha`). Bounded; the oldest entry goes first.

    `build_problem` uses :data:`STRUCTURES` unless given another cache (or None: no sharing). A pipeline
    that refines many layouts of a few structures may own one, sized to them.

    >>> cache = StructureCache(max_entries=2)
    >>> from sdm_core.datasets import make_chair_layout
    >>> p = build_problem(make_chair_layout(0), cache=cache)
    >>> q = build_problem(make_chair_layout(0), cache=cache)
    >>> len(cache), p.structure is q.structure
    (1, True)
    """

    def __init__(self, max_entries: int = 256):
        if isinstance(max_entries, bool) or not isinstance(max_entries, int) or max_entries < 1:
            raise InvalidInputError(f"`max_entries` must be an integer >= 1; got {max_entries!r}")
        self.max_entries = max_entries
        self._entries: dict = {}

    def get(self, key) -> dict | None:
        return self._entries.get(key)

    def put(self, key, structure: dict) -> None:
        if len(self._entries) >= self.max_entries:
            self._entries.pop(next(iter(self._entries)))
        self._entries[key] = structure

    def clear(self) -> None:
        self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)


STRUCTURES = StructureCache()
"""The default cache of :func:`build_problem` (shared by every call in this process and, forked, by
`refine_many`'s workers)."""


def build_problem(layout: Layout, *, alpha: float = REFINE.alpha, eps: float = REFINE.eps, ground_y: float | None = None,
                  bound_pad: float = REFINE.bound_pad, formulation: str = DEFAULT_FORMULATION,
                  cache: StructureCache | None = STRUCTURES) -> RefinementProblem:
    """Formulate the refinement of `layout` (docs/refinement.md) as arrays; no solver is imported.

    Parameters
    ----------
    layout : Layout
    alpha : float, default=10.0
        Weight of size changes.
    eps : float, default=0.1
        Contact depth band in units of the supported part's half size; in (0, 0.5).
    ground_y : float, optional
        Floor height; default the lowest bottom face of the input.
    bound_pad : float, default=0.25
        Variable box padding in units of D.
    formulation : {"contact", "paper"}, default="contact"
        :mod:`sdm_core.refine.contact`; ``eps`` is used by ``paper`` only.
    cache : StructureCache or None, default=STRUCTURES
        Where the structure (matrices, factorizations) is looked up and kept; None: built afresh.

    Returns
    -------
    RefinementProblem

    Raises
    ------
    LayoutError
        If `layout` is not a Layout, or a part has a zero half size (a collapsed refinement result).
    InvalidInputError
        If a parameter is out of range.

    Examples
    --------
    >>> from sdm_core.datasets import make_table_layout
    >>> problem = build_problem(make_table_layout(0, base="legs", stretchers="none"), formulation="paper")
    >>> problem.kind.value, problem.n_continuous, problem.n_binary
    ('MIQP', 30, 8)
    >>> build_problem(make_table_layout(0, base="legs", stretchers="none")).kind.value
    'QP'

    Notes
    -----
    O(n + R) rows for n parts and R relations; the pivoted QR that drops dependent equalities is done
    once per problem by the QP layer, not here.
    """
    if not isinstance(layout, Layout):
        raise LayoutError(f"`layout` must be a Layout; got {type(layout).__name__}")
    alpha = check_positive(alpha, "alpha")
    if alpha > MAX_ALPHA:
        raise InvalidInputError(f"`alpha` must be a float in the range (0, {MAX_ALPHA:g}]; got {alpha:g}. Larger "
                                "weights make the QP singular in floating point (sizes are then fixed: use "
                                "`fixed` for that)")
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    bound_pad = check_nonnegative(bound_pad, "bound_pad")
    formulation = check_formulation(formulation)
    centers, halves = layout.centers, layout.half_sizes
    flat = np.argwhere(halves <= 0)
    if len(flat):
        k, axis = (int(v) for v in flat[0])
        raise LayoutError(f"`parts[{k}].half_size` must be > 0 on every axis to refine; part "
                          f"{layout.names[k]!r} has 0 along {'xyz'[axis]} (collapsed by an earlier refinement). "
                          "Give it a positive size or remove the relations that collapse it")
    lo, hi = (centers - halves).min(axis=0), (centers + halves).max(axis=0)
    scale = float(np.max(hi - lo))
    if ground_y is None:
        ground_y = float(lo[1])
    else:
        if isinstance(ground_y, bool) or not np.isfinite(ground_y):
            raise InvalidInputError(f"`ground_y` must be a finite float or None; got {ground_y!r}")
        ground_y = float(ground_y)
    origin = lo.copy()
    n = layout.n_parts
    N = 6 * n
    x0 = np.hstack([(centers - origin) / scale, halves / scale]).reshape(n, 2, 3).reshape(-1)
    weights = np.tile(np.array([1.0, 1.0, 1.0, alpha, alpha, alpha]), n)
    extent = (hi - lo) / scale
    lb = np.tile(np.concatenate([-bound_pad * np.ones(3), np.zeros(3)]), n)
    ub = np.tile(np.concatenate([extent + bound_pad, np.ones(3)]), n)

    ground_rhs = (ground_y - origin[1]) / scale
    key, stable_choices = _structure_key(layout, centers, halves, eps, formulation)
    if cache is not None and not isinstance(cache, StructureCache):
        raise InvalidInputError(f"`cache` must be a StructureCache or None; got {type(cache).__name__}")
    cached = cache.get(key) if cache is not None else None
    if cached is not None:
        return _from_structure(cached, layout, alpha, eps, ground_y, bound_pad, origin, scale, x0, weights, lb, ub,
                               ground_rhs, formulation)
    relations, eq, ub_rows, cont, edges, cont_relation = _assemble(layout, centers, origin, scale, x0, eps,
                                                                   ground_rhs, formulation, stable_choices)
    A_eq, b_eq, eq_rel, recipe = eq.build(N)
    A_ub, b_ub, ub_rel, _ = ub_rows.build(N)
    A_cont, _, _, _ = cont.build(N)
    if A_cont.shape[0] * N <= 200_000:  # small: dense products are faster than sparse ones
        dense = A_cont.toarray()
        pos, neg = np.maximum(dense, 0.0), np.minimum(dense, 0.0)
    else:
        dense = None
        pos, neg = A_cont.copy(), A_cont.copy()
        pos.data, neg.data = np.maximum(pos.data, 0.0), np.minimum(neg.data, 0.0)
    structure = {"A_eq": A_eq, "eq_relation": eq_rel, "A_ub": A_ub, "b_ub": b_ub, "ub_relation": ub_rel,
                 "A_cont": A_cont, "cont_dense": dense, "cont_pos": pos, "cont_neg": neg,
                 "edges": tuple(edges), "relations": tuple(relations),
                 "cont_relation": cont_relation, "recipe": recipe,
                 "normals": np.array([sym.normal for sym in layout.symmetry]).reshape(-1, 3)}
    if cache is not None:
        cache.put(key, structure)
    return _from_structure(structure, layout, alpha, eps, ground_y, bound_pad, origin, scale, x0, weights, lb, ub,
                           ground_rhs, formulation)


def _assemble(layout: Layout, centers, origin, scale, x0, eps, ground_rhs, formulation, stable_choices):
    """The rows of docs/refinement.md, a family at a time (numpy over the relations of a family).

    Row order (what :attr:`RefinementProblem.relations` and the branch rows refer to): equalities are
    symmetry (six per pair: midpoint, two in-plane differences, three sizes), equal_length, ground,
    fixed; inequalities are, per part-to-part support edge in layout order, its two support rows (and
    under ``contact`` its four nesting rows), then the stable rows; containment rows (``paper``) are
    eight per edge: branch 0 then 1, each two axes of two rows.
    """
    index = layout.name_to_index
    names = layout.names
    relations: list[Relation] = []
    eq, ub_rows, cont = _RowBlocks(), _RowBlocks(), _RowBlocks()
    off = np.array([0, 3, 0, 3])  # (p_x, q_x, p_y, q_y) along one axis

    def cols4(x, y, axis):  # columns of rows over p_x[a], q_x[a], p_y[a], q_y[a]; x, y, axis (k,)
        return 6 * np.stack([x, x, y, y], axis=1) + axis[:, None] + off

    # symmetry: six rows per pair
    if layout.symmetry:
        ij = np.array([(index[s.parts[0]], index[s.parts[1]]) for s in layout.symmetry], dtype=np.int64)
        normal = np.array([s.normal for s in layout.symmetry], dtype=float)
        offset = np.array([s.offset for s in layout.symmetry], dtype=float)
        n_sym = len(ij)
        rel = len(relations) + np.arange(n_sym)
        relations.extend(Relation("symmetry", k, s.parts) for k, s in enumerate(layout.symmetry))
        u1, u2 = _plane_bases(normal)
        p_cols = 6 * np.repeat(ij, 3, axis=1) + np.array([0, 1, 2, 0, 1, 2])  # p_i (3), p_j (3)
        key = 6 * np.arange(n_sym)
        eq.add(key, p_cols, 0.5 * np.hstack([normal, normal]), -(offset + normal @ origin) / scale, rel,
               np.stack([np.full(n_sym, _SYM), np.arange(n_sym)], axis=1))
        eq.add(np.concatenate([key + 1, key + 2]), np.vstack([p_cols, p_cols]),
               np.vstack([np.hstack([u1, -u1]), np.hstack([u2, -u2])]), 0.0, np.concatenate([rel, rel]))
        q_cols = (6 * ij[:, None, :] + 3 + np.arange(3)[None, :, None]).reshape(-1, 2)  # (pair, axis): q_i, q_j
        eq.add((key[:, None] + 3 + np.arange(3)).ravel(), q_cols, [1.0, -1.0], 0.0, np.repeat(rel, 3))
    # equal length: each member after the first against the first
    base = 6 * len(layout.symmetry)
    groups = layout.equal_length_groups()
    if groups:
        rel0 = len(relations)
        relations.extend(Relation("equal_length", k, g.parts) for k, g in enumerate(groups))
        rows = np.array([(index[m], index[g.parts[0]], "xyz".index(g.axis), rel0 + k)
                         for k, g in enumerate(groups) for m in g.parts[1:]], dtype=np.int64)
        eq.add(base + np.arange(len(rows)), 6 * rows[:, :2] + 3 + rows[:, 2:3], [1.0, -1.0], 0.0, rows[:, 3])
        base += len(rows)
    # support, ground, containment: one pass over the edges for the relations and the edge arrays
    ground_j, ground_rel, sup = [], [], []  # sup: (i, j, t, s, support relation, layout index)
    edges: list[ContainmentEdge] = []
    cont_relation: list[int] = []
    below: dict[int, list[int]] = {}
    for k, edge in enumerate(layout.support):
        j = index[edge.supported]
        if edge.supporter == GROUND:
            ground_rel.append(len(relations))
            relations.append(Relation("ground", k, (GROUND, edge.supported)))
            ground_j.append(j)
            continue
        i = index[edge.supporter]
        t, s = layout.support_direction(edge)
        if edge.kind is SupportKind.BELOW:
            below.setdefault(j, []).append(i)
        sup.append((i, j, t, s, len(relations), k))
        depth = (f"depth {edge.depth[0]:g} to {edge.depth[1]:g} of {edge.supported}'s half size" if edge.depth
                 else "")
        relations.append(Relation("support", k, (edge.supporter, edge.supported), depth))
        cont_relation.append(len(relations))
        relations.append(Relation("containment", k, (edge.supporter, edge.supported)))
        if formulation == "paper":
            edges.append(ContainmentEdge(i, j, t, s, k))
    if ground_j:
        g = np.array(ground_j, dtype=np.int64)[:, None]
        eq.add(base + np.arange(len(g)), 6 * g + np.array([1, 4]), [1.0, -1.0], ground_rhs, ground_rel, (_GROUND, 0))
        base += len(g)
    n_ub = 0
    if sup:
        i, j, t, s, r, k = np.array(sup, dtype=np.int64).T
        E = len(i)
        s1 = s[:, None].astype(float)
        ones = np.ones((E, 1))
        rc = np.array(cont_relation, dtype=np.int64)
        # the two axes across the support direction, ascending
        other = np.array([[1, 2], [0, 2], [0, 1]], dtype=np.int64)[t]  # (E, 2)
        low, high = depth_ranges(layout, formulation, eps)[k].T
        low, high = low[:, None], high[:, None]
        if formulation == "contact":
            rows_per = 6
            key = rows_per * np.arange(E)
            # in u = s x[t]: lo_j <= hi_i <= hi_j (they meet, touching admitted; j ends beyond i)
            # with a depth range [a, b] of the edge (Support.depth; default [0, 2]): a q_j <= hi_i - lo_j <= b q_j
            ub_rows.add(key, cols4(j, i, t), np.hstack([s1, low - 1.0, -s1, -ones]), 0.0, r)
            ub_rows.add(key + 1, cols4(i, j, t), np.hstack([s1, ones, -s1, 1.0 - high]), 0.0, r)
            nests = nesting(layout)
            modes = np.array([[NEST_MODES.index(mode) for _, mode in nests[kk]] for kk in k.tolist()], dtype=np.int64)
            for slot in range(2):
                a, mode = other[:, slot], modes[:, slot]
                overlap = mode == 2
                sign = np.where(overlap, -1.0, 1.0)[:, None]
                # nested: outer, inner = (i, j) when the supported part is inside, else (j, i):
                # lo_outer <= lo_inner and hi_inner <= hi_outer; overlap: lo_i <= hi_j and lo_j <= hi_i
                outer, inner = np.where(mode == 0, i, j), np.where(mode == 0, j, i)
                first, second = np.where(overlap, i, outer), np.where(overlap, j, inner)
                ub_rows.add(key + 2 + 2 * slot, cols4(first, second, a), np.hstack([ones, -ones, -ones, sign]), 0.0, rc)
                ub_rows.add(key + 3 + 2 * slot, cols4(second, first, a), np.hstack([ones, sign, -ones, -ones]), 0.0, rc)
        else:
            rows_per = 2
            key = rows_per * np.arange(E)
            # eps q_j <= s (f_i - g_j) <= 2 eps q_j, with f_i - g_j = s (p_i - p_j) + q_i + q_j (an edge's
            # depth range [a, b], Support.depth, in place of [eps, 2 eps])
            cols = cols4(i, j, t)
            ub_rows.add(key, cols, np.hstack([-s1, -ones, s1, low - 1.0]), 0.0, r)
            ub_rows.add(key + 1, cols, np.hstack([s1, ones, -s1, 1.0 - high]), 0.0, r)
            # branch 0: supporter inside (inner i, outer j); branch 1: supported inside; per axis two rows:
            # outer low face <= inner low face ; inner high face <= outer high face
            for b, (inner, outer) in enumerate(((i, j), (j, i))):
                for slot in range(2):
                    a = other[:, slot]
                    row = 8 * np.arange(E) + 4 * b + 2 * slot
                    cont.add(row, cols4(outer, inner, a), [1.0, -1.0, -1.0, 1.0], 0.0, rc)
                    cont.add(row + 1, cols4(inner, outer, a), [1.0, 1.0, -1.0, -1.0], 0.0, rc)
        n_ub = rows_per * E
    # stable: two rows per axis, p_a - q_a <= p_j <= p_b + q_b
    if stable_choices:
        rows = []
        for jj, choice in stable_choices.items():
            r = len(relations)
            relations.append(Relation("stable", jj, (names[jj], *(names[i] for i in below[jj]))))
            rows.extend((jj, axis, a, b, r) for axis, a, b in choice)
        jj, axis, a, b, r = np.array(rows, dtype=np.int64).T
        key = n_ub + 2 * np.arange(len(rows))
        ax = axis[:, None] + np.array([0, 3, 0])
        ub_rows.add(key, 6 * np.stack([a, a, jj], axis=1) + ax, [1.0, -1.0, -1.0], 0.0, r)
        ub_rows.add(key + 1, 6 * np.stack([jj, b, b], axis=1) + axis[:, None] + np.array([0, 0, 3]), [1.0, -1.0, -1.0],
                    0.0, r)
    # fixed: one row per coordinate
    if layout.fixed:
        cols, rel = [], []
        for name, attrs in layout.fixed.items():
            i = index[name]
            for attr in attrs:
                what, axes = fixed_axes(attr)
                rel.extend([len(relations)] * len(axes))
                relations.append(Relation("fixed", (i, attr), (name,)))
                cols.extend(6 * i + a + (0 if what == "center" else 3) for a in axes)
        cols = np.array(cols, dtype=np.int64)
        eq.add(base + np.arange(len(cols)), cols[:, None], 1.0, x0[cols], rel, np.stack([np.full(len(cols), _FIXED), cols],
                                                                                       axis=1))
    return (relations, eq, ub_rows, cont, edges, np.array(cont_relation if formulation == "paper" else [],
                                                            dtype=np.int64))


def _structure_key(layout: Layout, centers, halves, eps: float, formulation: str):
    """What the problem's matrices depend on: names, relations, side signs, stable bounds, eps.

    Two layouts with the same key differ only in data (boxes, plane offsets, the floor), so their
    problems share every matrix (and the QP layer's factorization).
    """
    index = layout.name_to_index
    edges = []
    for edge in layout.support:
        s = 0
        if edge.kind is SupportKind.SIDE:
            t = "xyz".index(edge.axis)
            s = 1 if centers[index[edge.supporter], t] < centers[index[edge.supported], t] else -1
        edges.append((edge.supporter, edge.supported, edge.kind.value, edge.axis, s, edge.depth))
    stable = stable_bounds(layout, formulation)
    key = (layout.names, tuple(edges), tuple(sorted(stable.items())),
           tuple((sym.parts, tuple(sym.normal.tolist())) for sym in layout.symmetry),
           tuple((g.parts, g.axis) for g in layout.equal_length_groups()),
           tuple((name, attrs) for name, attrs in layout.fixed.items()), formulation,
           nesting(layout) if formulation == "contact" else eps)
    return key, stable


def _from_structure(st: dict, layout, alpha, eps, ground_y, bound_pad, origin, scale, x0, weights, lb, ub,
                    ground_rhs, formulation) -> RefinementProblem:
    """A problem from a (possibly shared) structure and this layout's data."""
    code, param = st["recipe"][:, 0], st["recipe"][:, 1]
    b_eq = np.zeros(len(code))
    sym = code == _SYM
    if sym.any():
        offsets = np.array([s.offset for s in layout.symmetry])
        k = param[sym]
        b_eq[sym] = -(offsets[k] + st["normals"][k] @ origin) / scale
    b_eq[code == _GROUND] = ground_rhs
    fixed = code == _FIXED
    b_eq[fixed] = x0[param[fixed]]
    big_m = np.maximum(st["cont_pos"] @ ub + st["cont_neg"] @ lb, TOL.big_m_floor) if st["cont_pos"].shape[0] else np.zeros(0)
    return RefinementProblem(
        layout=layout, alpha=alpha, eps=eps, ground_y=ground_y, bound_pad=bound_pad, origin=origin, scale=scale,
        x0=x0, weights=weights, lb=lb, ub=ub, A_eq=st["A_eq"], b_eq=b_eq, eq_relation=st["eq_relation"],
        A_ub=st["A_ub"], b_ub=st["b_ub"], ub_relation=st["ub_relation"], A_cont=st["A_cont"], big_m=big_m,
        edges=st["edges"], relations=st["relations"], cont_relation=st["cont_relation"], formulation=formulation,
        structure=st)


def _plane_bases(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u1, u2), (P, 3) each: orthonormal vectors spanning the planes orthogonal to the unit `normal` rows."""
    helper = np.zeros_like(normal)
    helper[np.arange(len(normal)), np.argmin(np.abs(normal), axis=1)] = 1.0
    u1 = _cross(normal, helper)
    u1 /= np.sqrt((u1**2).sum(axis=1))[:, None]
    return u1, _cross(normal, u1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (P, 3) arrays (np.cross costs ~30 us on a few rows)."""
    a0, a1, a2, b0, b1, b2 = a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)
