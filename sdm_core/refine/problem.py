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

from .._validation import check_nonnegative, check_open_interval, check_positive
from ..exceptions import InvalidInputError, LayoutError
from ..structures import GROUND, Layout, SupportKind
from .contact import DEFAULT_FORMULATION, check_formulation, nesting, stable_bounds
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
    for ``fixed``.
    """

    family: str
    key: object
    parts: tuple[str, ...]

    def describe(self) -> str:
        if self.family in ("support", "containment", "ground"):
            return f"{self.family} {self.parts[0]} -> {self.parts[1]}"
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
        r = self.A_cont @ np.asarray(v, dtype=float)[: self.n_continuous]
        return r.reshape(-1, 2, 4).max(axis=2)

    def describe(self) -> str:
        return (f"{self.kind.value}: {self.n_parts} parts, {self.n_continuous} continuous + {self.n_binary} "
                f"binary variables, {self.A_eq.shape[0]} equalities, {self.A_ub.shape[0]} inequalities, "
                f"{self.n_edges} containment edges")


class _Rows:
    """Sparse row accumulator: rows of (column, value) pairs with a right-hand side and a relation."""

    def __init__(self):
        self.rows: list[int] = []
        self.cols: list[int] = []
        self.vals: list[float] = []
        self.rhs: list[float] = []
        self.rel: list[int] = []
        self.recipe: list[tuple[int, int]] = []  # how the right-hand side follows from the data

    def add(self, entries, rhs: float, relation: int, recipe: tuple[int, int] = (0, 0)) -> None:
        cols, vals = zip(*entries)
        self.rows.extend([len(self.rhs)] * len(cols))
        self.cols.extend(cols)
        self.vals.extend(vals)
        self.rhs.append(rhs)
        self.rel.append(relation)
        self.recipe.append(recipe)

    def build(self, n: int):
        m = len(self.rhs)
        A = sp.csr_array((np.array(self.vals, dtype=float), (np.array(self.rows, dtype=np.int64),
                          np.array(self.cols, dtype=np.int64))), shape=(m, n))
        A.sum_duplicates()
        return A, np.array(self.rhs, dtype=float), np.array(self.rel, dtype=np.int64)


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


def _p(i: int, a: int) -> int:
    return 6 * i + a


def _q(i: int, a: int) -> int:
    return 6 * i + 3 + a


def build_problem(layout: Layout, *, alpha: float = 10.0, eps: float = 0.1, ground_y: float | None = None,
                  bound_pad: float = 0.25, formulation: str = DEFAULT_FORMULATION,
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
    index = {name: k for k, name in enumerate(layout.names)}
    relations: list[Relation] = []
    eq, ub_rows, cont = _Rows(), _Rows(), _Rows()

    def relation(family, key, parts) -> int:
        relations.append(Relation(family, key, tuple(parts)))
        return len(relations) - 1

    # symmetry
    for k, sym in enumerate(layout.symmetry):
        i, j = index[sym.parts[0]], index[sym.parts[1]]
        normal = sym.normal
        d = (sym.offset + normal @ origin) / scale
        r = relation("symmetry", k, sym.parts)
        eq.add([(_p(i, a), 0.5 * normal[a]) for a in range(3)] + [(_p(j, a), 0.5 * normal[a]) for a in range(3)],
               -d, r, (_SYM, k))
        for u in _plane_basis(normal):
            eq.add([(_p(i, a), u[a]) for a in range(3)] + [(_p(j, a), -u[a]) for a in range(3)], 0.0, r)
        for a in range(3):
            eq.add([(_q(i, a), 1.0), (_q(j, a), -1.0)], 0.0, r)
    # equal length
    for k, group in enumerate(layout.equal_length_groups()):
        t = "xyz".index(group.axis)
        r = relation("equal_length", k, group.parts)
        first = index[group.parts[0]]
        for name in group.parts[1:]:
            eq.add([(_q(index[name], t), 1.0), (_q(first, t), -1.0)], 0.0, r)
    # support, ground, containment, stable
    edges: list[ContainmentEdge] = []
    cont_relation: list[int] = []
    below: dict[int, list[int]] = {}
    nests = nesting(layout) if formulation == "contact" else ()
    for k, edge in enumerate(layout.support):
        j = index[edge.supported]
        if edge.supporter == GROUND:
            r = relation("ground", k, (GROUND, edge.supported))
            eq.add([(_p(j, 1), 1.0), (_q(j, 1), -1.0)], ground_rhs, r, (_GROUND, 0))
            continue
        i = index[edge.supporter]
        t, s = layout.support_direction(edge)
        r = relation("support", k, (edge.supporter, edge.supported))
        if edge.kind is SupportKind.BELOW:
            below.setdefault(j, []).append(i)
        if formulation == "contact":
            # in u = s x[t]: lo_j <= hi_i <= hi_j (they meet, touching admitted; j ends beyond i)
            ub_rows.add([(_p(j, t), s), (_q(j, t), -1.0), (_p(i, t), -s), (_q(i, t), -1.0)], 0.0, r)
            ub_rows.add([(_p(i, t), s), (_q(i, t), 1.0), (_p(j, t), -s), (_q(j, t), -1.0)], 0.0, r)
            rc = relation("containment", k, (edge.supporter, edge.supported))
            for a, mode in nests[k]:
                if mode == "overlap":  # lo_i <= hi_j and lo_j <= hi_i
                    for first, second in ((i, j), (j, i)):
                        ub_rows.add([(_p(first, a), 1.0), (_q(first, a), -1.0), (_p(second, a), -1.0),
                                     (_q(second, a), -1.0)], 0.0, rc)
                    continue
                outer, inner = (i, j) if mode == "supported_inside" else (j, i)
                # lo_outer <= lo_inner and hi_inner <= hi_outer
                ub_rows.add([(_p(outer, a), 1.0), (_q(outer, a), -1.0), (_p(inner, a), -1.0), (_q(inner, a), 1.0)],
                            0.0, rc)
                ub_rows.add([(_p(inner, a), 1.0), (_q(inner, a), 1.0), (_p(outer, a), -1.0), (_q(outer, a), -1.0)],
                            0.0, rc)
            continue
        band = [(_p(i, t), s), (_q(i, t), 1.0), (_p(j, t), -s), (_q(j, t), 1.0)]
        # eps q_j <= s (f_i - g_j) <= 2 eps q_j
        ub_rows.add([(c, -v) for c, v in band] + [(_q(j, t), eps)], 0.0, r)
        ub_rows.add(band + [(_q(j, t), -2.0 * eps)], 0.0, r)
        cont_relation.append(relation("containment", k, (edge.supporter, edge.supported)))
        edges.append(ContainmentEdge(i, j, t, s, k))
        for inner, outer in ((i, j), (j, i)):  # branch 0: supporter inside; branch 1: supported inside
            for a in range(3):
                if a == t:
                    continue
                # outer low face <= inner low face ; inner high face <= outer high face
                cont.add([(_p(outer, a), 1.0), (_q(outer, a), -1.0), (_p(inner, a), -1.0), (_q(inner, a), 1.0)],
                         0.0, cont_relation[-1])
                cont.add([(_p(inner, a), 1.0), (_q(inner, a), 1.0), (_p(outer, a), -1.0), (_q(outer, a), -1.0)],
                         0.0, cont_relation[-1])
    for j, rows in stable_choices.items():
        r = relation("stable", j, (layout.names[j], *(layout.names[i] for i in below[j])))
        for axis, a, b in rows:
            ub_rows.add([(_p(a, axis), 1.0), (_q(a, axis), -1.0), (_p(j, axis), -1.0)], 0.0, r)
            ub_rows.add([(_p(j, axis), 1.0), (_p(b, axis), -1.0), (_q(b, axis), -1.0)], 0.0, r)
    # fixed
    for name, attrs in layout.fixed.items():
        i = index[name]
        for attr in attrs:
            r = relation("fixed", (i, attr), (name,))
            for a in range(3):
                col = _p(i, a) if attr == "center" else _q(i, a)
                eq.add([(col, 1.0)], float(x0[col]), r, (_FIXED, col))

    A_eq, b_eq, eq_rel = eq.build(N)
    A_ub, b_ub, ub_rel = ub_rows.build(N)
    A_cont, _, _ = cont.build(N)
    pos, neg = A_cont.copy(), A_cont.copy()
    pos.data, neg.data = np.maximum(pos.data, 0.0), np.minimum(neg.data, 0.0)
    if A_cont.shape[0] * N <= 200_000:  # small: a dense product is faster than a sparse one
        pos, neg = pos.toarray(), neg.toarray()
    recipe = np.array(eq.recipe, dtype=np.int64).reshape(-1, 2)
    structure = {"A_eq": A_eq, "eq_relation": eq_rel, "A_ub": A_ub, "b_ub": b_ub, "ub_relation": ub_rel,
                 "A_cont": A_cont, "cont_pos": pos, "cont_neg": neg,
                 "edges": tuple(edges), "relations": tuple(relations),
                 "cont_relation": np.array(cont_relation, dtype=np.int64), "recipe": recipe,
                 "normals": np.array([sym.normal for sym in layout.symmetry]).reshape(-1, 3)}
    if cache is not None:
        cache.put(key, structure)
    return _from_structure(structure, layout, alpha, eps, ground_y, bound_pad, origin, scale, x0, weights, lb, ub,
                           ground_rhs, formulation)


def _structure_key(layout: Layout, centers, halves, eps: float, formulation: str):
    """What the problem's matrices depend on: names, relations, side signs, stable bounds, eps.

    Two layouts with the same key differ only in data (boxes, plane offsets, the floor), so their
    problems share every matrix (and the QP layer's factorization).
    """
    index = layout._index
    edges = []
    for edge in layout.support:
        s = 0
        if edge.kind is SupportKind.SIDE:
            t = "xyz".index(edge.axis)
            s = 1 if centers[index[edge.supporter], t] < centers[index[edge.supported], t] else -1
        edges.append((edge.supporter, edge.supported, edge.kind.value, edge.axis, s))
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


def _cross(a, b) -> list[float]:
    # np.cross costs ~25 us on 3-vectors; this runs once per symmetry pair in the hot path
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _plane_basis(normal: np.ndarray) -> tuple[list[float], list[float]]:
    """Two orthonormal vectors spanning the plane orthogonal to the unit `normal`."""
    n = [float(v) for v in normal]
    k = min(range(3), key=lambda a: abs(n[a]))
    helper = [0.0, 0.0, 0.0]
    helper[k] = 1.0
    u1 = _cross(n, helper)
    length = (u1[0] ** 2 + u1[1] ** 2 + u1[2] ** 2) ** 0.5
    u1 = [v / length for v in u1]
    return u1, _cross(n, u1)
