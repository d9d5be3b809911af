"""Non-rigid registration of the template box onto a part mesh (the paper's ``b_ij -> b'_ij``).

The template is scaled and translated onto the part's bounding box, then deformed coarse to fine
(Zollhöfer et al. 2014): on each resolution, for a decreasing sequence of stiffnesses, a few
iterations of

1. correspondences both ways with KD-trees: every template vertex to its nearest surface sample of the
   part (rejected when the normals disagree by more than ``max_normal_angle``), and every surface sample
   to its nearest template vertex (so that thin features and concave regions attract the template);
2. a data target per vertex: a point-to-plane projection onto the sample's tangent plane blended with
   the point-to-point target (``plane_weight``), averaged with the samples that chose the vertex;
3. as-rigid-as-possible rotations of every one-ring relative to the box (local step), then one sparse
   solve ``(a L + I) x = a b(R) + target`` (global step).

The matrix of step 3 depends only on the stiffness and the box, so it is factored once per stiffness and
reused for every iteration at it. The coarse result is carried to the next resolution by bilinear
interpolation on the cube's faces, where only the lowest stiffnesses run.

Parts far from box-like: the template is a closed genus-0 surface, so a handle or a frame with holes is
wrapped with a membrane across the hole (visible in the Chamfer distance and the preview), and an open
sheet is covered on both sides by the collapsed box. Several components are covered by one surface that
bridges them: on two parallel posts the template becomes a slab spanning both, its outer faces on the
posts' outer faces (measured: Chamfer 8e-3 of the diagonal squared against 5e-5 for one post). Register
such parts per component, or label the components as parts of their own. Thin, curved and open parts
register to within 1-2x the sampling floor of the Chamfer estimate (``Registration.chamfer_floor``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from .._extras import require
from ..exceptions import InvalidInputError, MeshError
from ..structures.box import Box
from ..structures.shape import mesh_arrays
from . import _mat3
from .chamfer import chamfer_distance, sample_surface
from .template import RESOLUTIONS, Template, get_template, parse_resolution

__all__ = ["Registration", "RegistrationConfig", "register_part", "register_parts"]


def validate_registration(cfg, owner: str) -> None:
    """Check (and normalize) the fields of a RegistrationConfig, named `owner` in the messages: every error
    names the field, the value and the range."""
    from .._validation import check_int, check_nonnegative, check_weights

    put = object.__setattr__
    put(cfg, "stiffness", check_weights(cfg.stiffness, f"{owner}.stiffness"))
    put(cfg, "fine_stiffness", check_weights(cfg.fine_stiffness, f"{owner}.fine_stiffness", allow_empty=True))
    put(cfg, "iterations", check_int(cfg.iterations, f"{owner}.iterations", minimum=1))
    put(cfg, "samples", check_int(cfg.samples, f"{owner}.samples", minimum=100))
    put(cfg, "quality_points", check_int(cfg.quality_points, f"{owner}.quality_points", minimum=100))
    put(cfg, "seed", check_int(cfg.seed, f"{owner}.seed", minimum=0))
    for name, high in (("plane_weight", 1.0), ("reverse_weight", None), ("max_normal_angle", float(np.pi))):
        value = check_nonnegative(getattr(cfg, name), f"{owner}.{name}")
        if high is not None and value > high:
            raise InvalidInputError(f"`{owner}.{name}` must be a float in the range [0, {high:g}]; got {value}")
        put(cfg, name, value)


@dataclass(frozen=True)
class RegistrationConfig:
    """Parameters of :func:`register_part` (defaults tuned on the analytic and procedural parts).

    Attributes
    ----------
    stiffness : tuple of float
        ARAP weights visited in order on the coarsest (4.8K) template, relative to the data term; scaled
        with the square of the grid refinement on finer templates so that they mean the same continuum
        energy.
    fine_stiffness : tuple of float
        Weights used on each finer template after the coarse pass.
    iterations : int
        Iterations per stiffness.
    samples : int
        Surface samples of the part used for correspondences.
    plane_weight : float in [0, 1]
        Share of the point-to-plane target in the data term.
    reverse_weight : float
        Weight of the part-to-template correspondences relative to the template-to-part ones.
    max_normal_angle : float
        Correspondences whose normals differ by more than this (radians) are ignored.
    quality_points : int
        Points sampled on each surface for the reported Chamfer distance.
    seed : int
    """

    stiffness: tuple = (30.0, 10.0, 3.0, 1.0, 0.3, 0.1)
    fine_stiffness: tuple = (0.1,)
    iterations: int = 6
    samples: int = 20000
    plane_weight: float = 0.7
    reverse_weight: float = 1.0
    max_normal_angle: float = np.deg2rad(75.0)
    quality_points: int = 10000
    seed: int = 0

    def __post_init__(self):
        validate_registration(self, "RegistrationConfig")


@dataclass(frozen=True, eq=False)
class Registration:
    """A template deformed onto a part.

    Attributes
    ----------
    vertices : (V, 3) float
        The registered positions (the template's connectivity, in the part's frame).
    template : Template
    box : Box
        The part's bounding box (the template's initial placement).
    chamfer : float
        Chamfer distance to the part surface (squared units, both directions summed).
    chamfer_relative : float
        ``chamfer / diagonal**2`` with the diagonal of the part's bounding box.
    chamfer_floor : float
        Chamfer distance between two independent samplings of the part itself with the same point count:
        what a perfect registration would measure (the sampling noise of the estimate).
    flipped_share : float
        Share of triangles folded over (normal opposite to the mean of its edge neighbours').
    iterations : int
    seconds : float
    name : str
    copy_of : str or None
        Set by :func:`register_parts` on a part whose mesh repeats an earlier one: that part's name (its
        registration, moved).
    """

    vertices: np.ndarray
    template: Template
    box: Box
    chamfer: float
    chamfer_relative: float
    chamfer_floor: float
    flipped_share: float
    iterations: int
    seconds: float
    name: str = field(default="part")
    copy_of: str | None = None  # set by register_parts: the part whose registration this one moved

    def mesh(self):
        """The registered mesh as a ``trimesh.Trimesh``."""
        return self.template.mesh(self.vertices)

    def summary(self) -> str:
        return (f"{self.name}: {self.template.name} template, chamfer {self.chamfer:.3g} "
                f"({self.chamfer_relative:.2e} of diagonal^2; sampling floor {self.chamfer_floor:.3g}), flipped {100 * self.flipped_share:.2f}% "
                f"of triangles, {self.iterations} iterations, {self.seconds:.2f} s")


def _check_mesh(mesh, name: str, min_extent: float | None):
    vertices, faces = mesh_arrays(name, mesh)
    used = vertices[np.unique(faces)]
    lower, upper = used.min(axis=0), used.max(axis=0)
    extent = upper - lower
    diagonal = float(np.linalg.norm(extent))
    if diagonal == 0.0:
        raise MeshError(f"part {name!r}: all vertices of the mesh are one point; nothing to register")
    flat = extent <= 1e-9 * diagonal
    if flat.any() and min_extent is None:
        axes = ", ".join("xyz"[k] for k in np.flatnonzero(flat))
        raise MeshError(f"part {name!r}: the bounding box has zero volume (no extent along {axes}); give "
                        "the part a thickness or pass min_extent (e.g. 0.01 of the diagonal)")
    if min_extent is not None:
        extent = np.maximum(extent, float(min_extent) * diagonal)
    return Box((lower + upper) / 2.0, extent / 2.0), diagonal


def register_part(mesh, *, resolution="19.2k", config: RegistrationConfig | None = None,
                  name: str = "part", min_extent: float | None = None) -> Registration:
    """Deform the template box onto `mesh`.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The part: any triangle mesh (open, non-manifold or several components are fine).
    resolution : {"4.8k", "19.2k", "76.8k"}, default "19.2k"
    config : RegistrationConfig, optional
    name : str, default "part"
        Used in messages.
    min_extent : float, optional
        Pads every extent of the bounding box to at least this fraction of its diagonal (for flat parts,
        whose bounding box would otherwise have zero volume).

    Returns
    -------
    Registration

    Raises
    ------
    MeshError
        Empty mesh, NaN vertices, a mesh of one point, or a zero-volume bounding box without
        `min_extent`.

    Examples
    --------
    >>> import trimesh
    >>> reg = register_part(trimesh.creation.cylinder(radius=0.1, height=1.0), resolution="4.8k")
    >>> reg.vertices.shape, reg.chamfer_relative < 1e-4
    ((2402, 3), True)
    """
    cfg = config or RegistrationConfig()
    if not isinstance(cfg, RegistrationConfig):
        raise InvalidInputError(f"`config` must be a RegistrationConfig; got {type(cfg).__name__}")
    if min_extent is not None and not (1e-6 <= float(min_extent) < 1.0):
        raise InvalidInputError(f"min_extent must be in [1e-6, 1) (a fraction of the diagonal); got {min_extent}")
    target_res = parse_resolution(resolution)
    start = time.perf_counter()
    box, diagonal = _check_mesh(mesh, name, min_extent)
    try:
        points, normals = sample_surface(mesh, cfg.samples, seed=cfg.seed)
    except MeshError as err:
        raise MeshError(f"part {name!r}: {err}") from None
    order = _morton_order(points)  # neighbouring samples next to each other: the reverse queries run 1.9x faster
    points, normals = points[order], normals[order]
    oriented = bool(getattr(mesh, "is_watertight", False) and getattr(mesh, "is_winding_consistent", False))
    if oriented and float(getattr(mesh, "volume", 1.0)) < 0:
        normals = -normals
    target = _Target(points, normals, cKDTree(points), oriented, cfg)
    levels = [res for res in sorted(RESOLUTIONS) if res <= target_res]  # coarse to fine, as template defines them
    x = None
    iterations = 0
    for k, res in enumerate(levels):
        tpl = get_template(res)
        rest = box.center + tpl.vertices * (2.0 * box.half_size)
        if x is None:
            x = rest.copy()
        else:
            x = get_template(levels[k - 1]).prolong(x, tpl)
        refine = (tpl.cells / 20.0) ** 2
        schedule = cfg.stiffness if k == 0 else cfg.fine_stiffness
        arap = _Arap(tpl, rest)
        for stiffness in schedule:
            x = arap.run(x, stiffness * refine, cfg.iterations, target)
            iterations += cfg.iterations
    tpl = get_template(target_res)
    registered = tpl.mesh(x)
    chamfer = chamfer_distance(registered, mesh, points=cfg.quality_points, seed=cfg.seed + 7)
    floor = chamfer_distance(mesh, mesh, points=cfg.quality_points, seed=cfg.seed + 7)
    x.flags.writeable = False
    return Registration(x, tpl, box, chamfer, chamfer / diagonal ** 2, floor, flipped_share(tpl, x), iterations,
                        time.perf_counter() - start, name)


#: two parts are copies when their faces are equal and their vertices differ by one translation to within
#: this fraction of the part's bounding-box diagonal
COPY_TOLERANCE = 1e-9


def register_parts(meshes, *, resolution="19.2k", config: RegistrationConfig | None = None, names=None,
                   min_extent: float | None = None) -> list[Registration]:
    """:func:`register_part` for each of `meshes`, each distinct mesh registered once.

    Shapes repeat parts: the four legs of a chair are often one mesh at four places (41 % of the parts of
    the 40 procedural chairs of ``sdm demo``). A mesh with the same faces as an earlier one and the same
    vertices moved by one translation (to within ``COPY_TOLERANCE`` of its diagonal) gets that mesh's
    registration moved by the difference of their bounding-box centres: every step of the registration
    commutes with a translation, so this is what its own registration would give, up to rounding and
    ties between equidistant correspondences; and copies get equal features. Its ``seconds`` is 0 and
    ``copy_of`` names the part whose registration it moved.

    Parameters
    ----------
    meshes : sequence of trimesh.Trimesh
    names : sequence of str, optional
        One per mesh (default ``part0``, ``part1``, ...).
    resolution, config, min_extent
        As :func:`register_part`.
    """
    meshes = list(meshes)
    names = [f"part{k}" for k in range(len(meshes))] if names is None else list(names)
    if len(names) != len(meshes):
        raise InvalidInputError(f"names must give one name per mesh; got {len(names)} names for {len(meshes)} meshes")
    out: list[Registration] = []
    originals: list[tuple[np.ndarray, np.ndarray, Registration]] = []  # (faces, vertices from the box centre, result)
    for mesh, name in zip(meshes, names):
        box, diagonal = _check_mesh(mesh, name, min_extent)
        faces = np.asarray(mesh.faces)
        centred = np.asarray(mesh.vertices, dtype=float) - box.center
        for faces0, centred0, reg in originals:
            if (faces0.shape == faces.shape and centred0.shape == centred.shape and np.array_equal(faces0, faces)
                    and np.abs(centred0 - centred).max() <= COPY_TOLERANCE * diagonal):
                moved = reg.vertices + (box.center - reg.box.center)
                moved.flags.writeable = False
                out.append(replace(reg, vertices=moved, box=box, seconds=0.0, name=name, copy_of=reg.name))
                break
        else:
            reg = register_part(mesh, resolution=resolution, config=config, name=name, min_extent=min_extent)
            originals.append((faces, centred, reg))
            out.append(reg)
    return out


def _morton_order(points: np.ndarray, bits: int = 10) -> np.ndarray:
    """The permutation that sorts `points` (n, 3) along a Z-order curve over their bounding box.

    Every iteration queries all surface samples against a tree of the moving vertices; in this order
    consecutive queries walk the same branches (20,000 samples against 2402 vertices: 11.3 ms instead of
    21.6 ms on one thread)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    cells = ((points - lo) / np.maximum(hi - lo, 1e-300) * (2 ** bits - 1)).astype(np.uint64)
    code = np.zeros(len(points), dtype=np.uint64)
    for bit in range(bits):
        for axis in range(3):
            code |= ((cells[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    return np.argsort(code, kind="stable")


QUERY_WORKERS = -1
"""Threads of the nearest-neighbour queries (-1: every core). The process pools of
:func:`sdm_core.datasets.prepare` set 1 in each worker: with one worker per core, threads per query
only compete (2 workers on 2 cores: 5.3 s per chair shape with one thread each, 7.0 s with two)."""


@dataclass
class _Target:
    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree
    oriented: bool
    cfg: RegistrationConfig

    def data_targets(self, x: np.ndarray, vnormals: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        cos_max = np.cos(cfg.max_normal_angle)
        _, idx = self.tree.query(x, workers=QUERY_WORKERS)
        c, nc = self.points[idx], self.normals[idx]
        agree = np.einsum("ij,ij->i", nc, vnormals)
        ok = (agree if self.oriented else np.abs(agree)) >= cos_max
        proj = x + np.einsum("ij,ij->i", c - x, nc)[:, None] * nc
        forward = cfg.plane_weight * proj + (1.0 - cfg.plane_weight) * c
        # reverse: every sample pulls its nearest vertex
        _, vidx = cKDTree(x).query(self.points, workers=QUERY_WORKERS)
        agree_r = np.einsum("ij,ij->i", self.normals, vnormals[vidx])
        ok_r = (agree_r if self.oriented else np.abs(agree_r)) >= cos_max
        n = len(x)
        count = np.bincount(vidx[ok_r], minlength=n).astype(float)
        sums = np.stack([np.bincount(vidx[ok_r], weights=self.points[ok_r, d], minlength=n) for d in range(3)], 1)
        w_f = ok.astype(float)
        w_r = np.where(count > 0, cfg.reverse_weight, 0.0)
        mean_r = sums / np.maximum(count, 1.0)[:, None]
        total = w_f + w_r
        out = x.copy()
        has = total > 0
        out[has] = (w_f[has, None] * forward[has] + w_r[has, None] * mean_r[has]) / total[has, None]
        return out


class _Arap:
    """ARAP against the box-scaled template, with a data term; factorization per stiffness."""

    def __init__(self, template: Template, rest: np.ndarray):
        igl = require("igl")

        self.template = template
        self.rest = rest
        n = template.n_vertices
        lap = -sp.csr_matrix(igl.cotmatrix(rest, template.faces))  # PSD
        self.laplacian = lap
        i, j = template.edges.T
        w = -np.asarray(lap[i, j]).ravel()
        self.src, self.dst = np.r_[i, j], np.r_[j, i]
        self.weight = np.r_[w, w]
        self.rest_edges = rest[self.src] - rest[self.dst]
        half = 0.5 * self.weight[:, None] * self.rest_edges
        own = np.zeros((n, 3))
        np.add.at(own, self.src, half)
        # b[:, r] = K vec_v(R[v][r, :]): sum_j w_ij (R_i + R_j)(r_i - r_j) / 2
        self.rotation_rhs = (sp.csr_matrix((own.ravel(), (np.repeat(np.arange(n), 3), np.arange(3 * n))),
                                           shape=(n, 3 * n))
                             + sp.csr_matrix((half.ravel(), (np.repeat(self.src, 3),
                                                             (3 * self.dst[:, None] + np.arange(3)).ravel())),
                                             shape=(n, 3 * n))).tocsr()
        rest_n = template.vertex_normals(rest)
        self.rest_normals = rest_n
        self.normal_scale = float(np.mean(self.weight * np.einsum("ij,ij->i", self.rest_edges, self.rest_edges)))
        # covariance M_i = sum_j w_ij (x_i - x_j)(r_i - r_j)^T as a sparse map of x
        self.edge_op = sp.csr_matrix((np.r_[np.ones(len(self.src)), -np.ones(len(self.src))],
                                      (np.r_[np.arange(len(self.src)), np.arange(len(self.src))],
                                       np.r_[self.src, self.dst])), shape=(len(self.src), n))

    def rotations(self, x: np.ndarray, cur_n: np.ndarray) -> np.ndarray:
        """(3, 3, V) best rotations of every one-ring from the rest to `x` (SoA); `cur_n` its vertex normals."""
        n = self.template.n_vertices
        cur_edges = self.edge_op @ x  # (2E, 3)
        we = self.weight[:, None] * cur_edges
        cov = np.empty((3, 3, n))
        for a in range(3):
            for b in range(3):
                cov[a, b] = np.bincount(self.src, weights=we[:, a] * self.rest_edges[:, b], minlength=n)
        cov += self.normal_scale * np.einsum("ia,ib->abi", cur_n, self.rest_normals)
        rot, _ = _mat3.polar(cov)
        return rot

    def run(self, x: np.ndarray, stiffness: float, iterations: int, target: _Target) -> np.ndarray:
        n = self.template.n_vertices
        system = (stiffness * self.laplacian + sp.identity(n, format="csr")).tocsc()
        lu = spla.splu(system, permc_spec="MMD_AT_PLUS_A")
        for _ in range(iterations):
            normals = self.template.vertex_normals(x)  # once: the rotations and the data term both use them
            rot = self.rotations(x, normals)
            # row 3v + s, column r: R_v[r, s]
            cols = rot.transpose(2, 1, 0).reshape(3 * n, 3)
            b = self.rotation_rhs @ cols
            data = target.data_targets(x, normals)
            x = lu.solve(np.asfortranarray(stiffness * b + data))
        return x


def flipped_share(template: Template, vertices: np.ndarray) -> float:
    """Share of triangles folded over: normal against the mean normal of the faces within three edge hops.

    A smooth bend keeps every triangle in agreement with its neighbourhood; a pleat or a fold turns a
    strip of triangles against the surface around it.
    """
    tri = vertices[template.faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = normals / np.where(length > 0, length, 1.0)
    mean = template.face_neighbourhood @ normals
    return float(np.mean(np.einsum("ij,ij->i", normals, mean) < 0))
