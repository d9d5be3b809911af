"""The template box: a closed unit cube with a regular grid on each face (the paper's ``box_0``).

Every part of every shape is represented as a deformation of this one mesh, so everything that depends
only on the template (one-ring neighbourhoods, cotangent weights, the factorizations of
:mod:`sdm_core.geometry.features`) is computed once per resolution and cached.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .._extras import require
from ..exceptions import InvalidInputError

__all__ = ["RESOLUTIONS", "Template", "get_template", "parse_resolution", "restrict"]

#: triangles of the template -> grid cells per face side (12 * cells**2 triangles)
RESOLUTIONS = {4800: 20, 19200: 40, 76800: 80}
_NAMES = {"4.8k": 4800, "19.2k": 19200, "76.8k": 76800}


def parse_resolution(value) -> int:
    """The template's triangle count from ``"4.8k"``, ``"19.2K"``, ``19200`` or ``"19200"``.

    >>> parse_resolution("19.2k"), parse_resolution(4800)
    (19200, 4800)
    """
    if isinstance(value, Template):
        return value.n_faces
    text = str(value).strip().lower()
    if text in _NAMES:
        return _NAMES[text]
    if re.fullmatch(r"\d+", text) and int(text) in RESOLUTIONS:
        return int(text)
    raise InvalidInputError(f"resolution must be one of {sorted(_NAMES, key=_NAMES.get)} "
                            f"(or {sorted(RESOLUTIONS)} triangles); got {value!r}")


@dataclass(frozen=True, eq=False)
class Template:
    """The unit cube ``[-0.5, 0.5]^3`` triangulated with ``cells`` grid cells per face side.

    Attributes
    ----------
    cells : int
        Grid cells per face side (20, 40 or 80).
    vertices : (V, 3) float
        ``V = 6 cells**2 + 2``.
    faces : (F, 3) int
        ``F = 12 cells**2``, counter-clockwise seen from outside (outward normals).
    grid : (V, 3) int
        Integer lattice coordinates of each vertex in ``[0, cells]^3``.
    edges : (E, 2) int
        Undirected edges, ``i < j``; ``E = 18 cells**2``.
    cot_weights : (E,) float
        Cotangent weight ``(cot a + cot b) / 2`` of each edge.
    laplacian : (V, V) sparse
        Positive semi-definite cotangent Laplacian, ``(L x)_i = sum_j w_ij (x_i - x_j)``.
    neighbors : (V, K) int
        One-ring neighbours padded with ``-1`` (K the largest valence).
    """

    cells: int
    vertices: np.ndarray
    faces: np.ndarray
    grid: np.ndarray
    edges: np.ndarray
    cot_weights: np.ndarray
    laplacian: sp.csr_matrix
    neighbors: np.ndarray

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def name(self) -> str:
        return {v: k for k, v in _NAMES.items()}[self.n_faces]

    @functools.cached_property
    def adjacency(self) -> sp.csr_matrix:
        """(V, V) 0/1 adjacency of the mesh graph."""
        n = self.n_vertices
        i, j = self.edges.T
        a = sp.coo_matrix((np.ones(2 * len(i)), (np.r_[i, j], np.r_[j, i])), shape=(n, n))
        return a.tocsr()

    @functools.cached_property
    def vertex_faces(self) -> sp.csr_matrix:
        """(V, F) incidence of vertices and faces (sums face quantities onto vertices)."""
        f = self.faces
        rows = f.ravel()
        cols = np.repeat(np.arange(len(f)), 3)
        return sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(self.n_vertices, len(f)))

    @functools.cached_property
    def face_adjacency(self) -> sp.csr_matrix:
        """(F, F) 0/1 adjacency of faces sharing an edge."""
        pairs = self.mesh().face_adjacency
        f = self.n_faces
        return sp.csr_matrix((np.ones(2 * len(pairs)), (pairs.ravel(), pairs[:, ::-1].ravel())), shape=(f, f))

    @functools.cached_property
    def face_neighbourhood(self) -> sp.csr_matrix:
        """(F, F) 0/1 matrix of faces within three edge hops of each other (including itself)."""
        step = self.face_adjacency + sp.identity(self.n_faces, format="csr")
        near = step @ step @ step
        near.data[:] = 1.0
        return near.tocsr()

    def mesh(self, vertices: np.ndarray | None = None):
        """A ``trimesh.Trimesh`` of the template's connectivity with `vertices` (default: the cube)."""
        trimesh = require("trimesh")

        v = self.vertices if vertices is None else np.asarray(vertices, dtype=float)
        return trimesh.Trimesh(v, self.faces, process=False)

    def vertex_normals(self, vertices: np.ndarray) -> np.ndarray:
        """(V, 3) unit area-weighted vertex normals of the template connectivity at `vertices` (V, 3)."""
        tri = vertices[self.faces]
        face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n = self.vertex_faces @ face_n
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(length > 0, length, 1.0)

    def prolong(self, vertices: np.ndarray, fine: Template) -> np.ndarray:
        """Positions of `fine`'s vertices interpolated bilinearly on this template's deformed faces.

        `vertices` (V, 3) are this (coarser) template's deformed positions; `fine` has a multiple of its
        cells per side. Exact on the undeformed cube.
        """
        factor = fine.cells // self.cells
        if factor * self.cells != fine.cells or factor < 1:
            raise InvalidInputError(f"cannot prolong from {self.cells} to {fine.cells} cells per side; "
                                    "the finer grid must be a multiple of the coarser")
        lookup = _lattice_index(self.grid, self.cells)
        g = fine.grid.astype(float) / factor
        out = np.empty((fine.n_vertices, 3))
        # each fine vertex lies on a face of the coarse cube: pick an axis where it is on the boundary
        on_face = (g == 0) | (g == self.cells)
        axis = np.argmax(on_face, axis=1)
        for a in range(3):
            sel = axis == a
            if not sel.any():
                continue
            b, c = (a + 1) % 3, (a + 2) % 3
            u, v = g[sel, b], g[sel, c]
            u0 = np.minimum(np.floor(u), self.cells - 1).astype(int)
            v0 = np.minimum(np.floor(v), self.cells - 1).astype(int)
            fu, fv = (u - u0)[:, None], (v - v0)[:, None]
            fixed = g[sel, a].astype(int)

            def corner(du, dv, u0=u0, v0=v0, fixed=fixed, a=a, b=b, c=c):
                lattice = np.empty((len(u0), 3), dtype=int)
                lattice[:, a], lattice[:, b], lattice[:, c] = fixed, u0 + du, v0 + dv
                return vertices[lookup[lattice[:, 0], lattice[:, 1], lattice[:, 2]]]

            out[sel] = ((1 - fu) * (1 - fv) * corner(0, 0) + fu * (1 - fv) * corner(1, 0)
                        + fu * fv * corner(1, 1) + (1 - fu) * fv * corner(0, 1))
        return out


def restrict(vertices: np.ndarray, fine: Template, coarse: Template) -> np.ndarray:
    """The positions of `coarse`'s vertices picked from `fine`'s deformed `vertices` (V_fine, 3): the
    coarse grid is a subset of the fine one (for previews and multi-resolution comparisons)."""
    factor = fine.cells // coarse.cells
    if factor * coarse.cells != fine.cells or factor < 1:
        raise InvalidInputError(f"cannot restrict from {fine.cells} to {coarse.cells} cells per side; "
                                "the finer grid must be a multiple of the coarser")
    lookup = _lattice_index(fine.grid, fine.cells)
    g = coarse.grid * factor
    return np.asarray(vertices)[lookup[g[:, 0], g[:, 1], g[:, 2]]]


def _lattice_index(grid: np.ndarray, cells: int) -> np.ndarray:
    lookup = np.full((cells + 1,) * 3, -1, dtype=np.int64)
    lookup[grid[:, 0], grid[:, 1], grid[:, 2]] = np.arange(len(grid))
    return lookup


@functools.cache
def _build(cells: int) -> Template:
    igl = require("igl")

    r = np.arange(cells + 1)
    lattice = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    boundary = ((lattice == 0) | (lattice == cells)).any(axis=1)
    grid = lattice[boundary]
    lookup = _lattice_index(grid, cells)
    faces = []
    cu, cv = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
    cu, cv = cu.ravel(), cv.ravel()
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3  # e_b x e_c = e_a
        for side in (0, cells):
            def idx(du, dv, a=a, b=b, c=c, side=side):
                lat = np.empty((len(cu), 3), dtype=int)
                lat[:, a], lat[:, b], lat[:, c] = side, cu + du, cv + dv
                return lookup[lat[:, 0], lat[:, 1], lat[:, 2]]

            p00, p10, p11, p01 = idx(0, 0), idx(1, 0), idx(1, 1), idx(0, 1)
            quad_faces = np.concatenate([np.stack([p00, p10, p11], 1), np.stack([p00, p11, p01], 1)])
            faces.append(quad_faces if side == cells else quad_faces[:, ::-1])
    faces = np.concatenate(faces).astype(np.int64)
    vertices = grid / cells - 0.5
    cot = -igl.cotmatrix(vertices, faces)  # igl's is negative semi-definite
    cot = sp.csr_matrix(cot)
    upper = sp.triu(cot, k=1).tocoo()
    i, j, w = upper.row, upper.col, -upper.data
    # zero-weight edges (the grid's diagonals) are still edges of the mesh: list them from the faces
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges = np.unique(e, axis=0)
    weight = sp.coo_matrix((w, (i, j)), shape=(len(vertices),) * 2).tocsr()
    cot_weights = np.asarray(weight[edges[:, 0], edges[:, 1]]).ravel()
    n = len(vertices)
    adj = sp.coo_matrix((np.ones(2 * len(edges)), (edges.ravel(), edges[:, ::-1].ravel())), shape=(n, n)).tocsr()
    valence = np.diff(adj.indptr)
    neighbors = np.full((n, valence.max()), -1, dtype=np.int64)
    slot = np.arange(adj.nnz) - np.repeat(adj.indptr[:-1], valence)
    neighbors[np.repeat(np.arange(n), valence), slot] = adj.indices
    for arr in (vertices, faces, grid, edges, cot_weights, neighbors):
        arr.flags.writeable = False
    return Template(cells, vertices, faces, grid, edges, cot_weights, cot, neighbors)


def get_template(resolution="19.2k") -> Template:
    """The cached template box at `resolution` (``"4.8k"``, ``"19.2k"`` (default) or ``"76.8k"``).

    Examples
    --------
    >>> t = get_template("4.8k")
    >>> t.n_faces, t.n_vertices, t.mesh().is_watertight
    (4800, 2402, True)
    """
    return _build(RESOLUTIONS[parse_resolution(resolution)])
