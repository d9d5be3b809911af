"""Evaluation metrics: point-cloud distances (CD, EMD), set metrics (MMD, COV, 1-NNA, JSD), the report of
`sdm evaluate` (see :mod:`.pointclouds` and :mod:`.sets` for every convention), and structure metrics
(constraint violations, physical stability, relation precision/recall: :mod:`.structure`)."""

from __future__ import annotations

import logging
import time
import warnings
from os import PathLike
from pathlib import Path

import numpy as np

from .._extras import require
from .._validation import check_vertices
from ..exceptions import InvalidInputError
from .pointclouds import chamfer, emd_approx, emd_exact, nearest_chamfer, pairwise_chamfer, pairwise_emd
from .sets import (
    JSDRangeWarning,
    coverage,
    jsd,
    minimum_matching_distance,
    normalize,
    occupancy_grid,
    one_nna,
    outside_share,
)
from .structure import constraint_violations, physical_stability, relation_scores

log = logging.getLogger(__name__)

__all__ = ["JSDRangeWarning", "chamfer", "chamfer_set_metrics", "constraint_violations", "coverage", "emd_approx", "emd_exact",
           "evaluate_sets", "jsd", "load_clouds", "minimum_matching_distance", "nearest_chamfer", "normalize",
           "occupancy_grid", "one_nna", "outside_share", "pairwise_chamfer", "pairwise_emd", "physical_stability", "relation_scores"]

_MESHES = (".obj", ".ply", ".glb", ".gltf", ".off", ".stl")


def _load_one(path: Path, points: int, seed: int) -> np.ndarray:
    """One shape as a point cloud; every problem with the file is an InvalidInputError naming it."""
    from ..geometry import sample_surface
    from ..io.meshes import load_mesh

    if path.suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as err:
            raise InvalidInputError(f"{path}: not a NumPy array file ({str(err).splitlines()[0][:120]})") from None
        if arr.ndim != 2 or arr.shape[1] != 3 or arr.dtype.kind not in "iuf":
            raise InvalidInputError(f"{path}: a point cloud file must hold an (N, 3) array of numbers; got shape "
                                    f"{arr.shape} of {arr.dtype}")
        if len(arr) == 0:
            raise InvalidInputError(f"{path}: the point cloud is empty")
        return check_vertices(arr, str(path), error=InvalidInputError)
    trimesh = require("trimesh")
    if path.suffix.lower() == ".ply":  # a PLY may hold points only
        try:
            loaded = trimesh.load(path, process=False)
        except Exception as err:  # trimesh raises many kinds on broken files  # noqa: BLE001
            raise InvalidInputError(f"{path}: cannot read it ({type(err).__name__}: {err})"[:300]) from None
        if isinstance(loaded, trimesh.PointCloud):
            if len(loaded.vertices) == 0:
                raise InvalidInputError(f"{path}: the point cloud is empty")
            return check_vertices(loaded.vertices, str(path), error=InvalidInputError)
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise InvalidInputError(f"{path}: neither a mesh with faces nor a point cloud")
        check_vertices(loaded.vertices, str(path), error=InvalidInputError)
        return sample_surface(loaded, points, seed=seed)[0]  # read once, not again by load_mesh
    mesh = load_mesh(path)  # checks text, header, vertices; MeshError names the file
    return sample_surface(mesh, points, seed=seed)[0]


def load_clouds(folder: str | PathLike, *, points: int = 2048, seed: int = 0) -> tuple[list, list]:
    """The shapes of `folder`: ``(names, clouds)``. Meshes (OBJ/PLY/GLB/OFF/STL) are sampled uniformly on
    their surfaces with `points` points and `seed`; point clouds (``.npy`` (N, 3) arrays, PLY without
    faces) are used as given. Shape folders (``<shape>/shape.obj``, as `sdm generate` writes them) count
    as one shape each."""
    root = Path(folder)
    if not root.is_dir():
        raise InvalidInputError(f"{str(root)!r} is not a folder of shapes")
    files = []
    for entry in sorted(root.iterdir()):
        if entry.is_dir() and (entry / "shape.obj").is_file():
            files.append((entry.name, entry / "shape.obj"))
        elif entry.is_file() and (entry.suffix.lower() in _MESHES or entry.suffix == ".npy"):
            files.append((entry.stem, entry))
    if not files:
        raise InvalidInputError(f"{str(root)!r} holds no shape (meshes {', '.join(_MESHES)}, .npy point clouds or "
                                "shape folders with shape.obj)")
    return [n for n, _ in files], [_load_one(p, points, seed) for _, p in files]


def _same_size(clouds, points: int, seed: int) -> np.ndarray:
    """Stack clouds, subsampling (seeded) the larger ones to the smallest count present (at most `points`)."""
    n = min(min(len(c) for c in clouds), points)
    rng = np.random.default_rng(seed)
    return np.stack([c if len(c) == n else c[rng.choice(len(c), n, replace=False)] for c in clouds])


def chamfer_set_metrics(generated, reference, *, workers: int = -1) -> dict:
    """MMD-CD, COV-CD and 1-NNA-CD of two stacked sets of clouds, (G, n, 3) and (R, n, 3), from the exact
    nearest neighbours of :func:`~sdm_core.metrics.pointclouds.nearest_chamfer` (no full matrices: the
    same numbers as :func:`minimum_matching_distance`, :func:`coverage` and :func:`one_nna` on the
    matrices of :func:`pairwise_chamfer`, ties included). ``cd_pairs`` says how many of the pairs of the
    union were computed exactly."""
    from .pointclouds import nearest_chamfer

    gen, ref = np.asarray(generated, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    n_ref = len(ref)
    if gen.ndim != 3 or ref.ndim != 3 or gen.shape[1:] != ref.shape[1:]:
        raise InvalidInputError(f"the two sets must be stacked clouds of one size, (G, n, 3) and (R, n, 3); got "
                                f"{gen.shape} and {ref.shape}")
    union = np.concatenate([ref, gen])  # the order of one_nna's block matrix: references first
    is_gen = np.r_[np.zeros(n_ref, dtype=np.int64), np.ones(len(gen), dtype=np.int64)]
    near = nearest_chamfer(union, is_gen, workers=workers)
    nearest_ref, nearest_gen = near["min"][:, 0], near["min"][:, 1]
    # a cloud is classified as a reference when its nearest reference is at least as near (first index wins)
    predicted_gen = ~(nearest_ref <= nearest_gen)
    return {"mmd_cd": float(nearest_gen[:n_ref].mean()),
            "cov_cd": float(len(np.unique(near["argmin"][n_ref:, 0])) / n_ref),
            "1nna_cd": float((predicted_gen == is_gen.astype(bool)).mean()),
            "cd_pairs": {"exact": near["pairs_exact"], "total": near["pairs_total"]}}


def evaluate_sets(generated, reference, *, emd: str = "exact", normalization: str = "unit-sphere",
                  points: int = 2048, seed: int = 0, emd_points: int = 512, workers: int = 1,
                  executor=None, progress: bool = False) -> dict:
    """The set metrics of `generated` against `reference` (lists of (n_i, 3) clouds).

    Returns the report `sdm evaluate` writes: ``mmd_cd``, ``cov_cd``, ``1nna_cd``, ``mmd_emd``,
    ``cov_emd``, ``1nna_emd`` (None with ``emd="none"``), ``jsd`` (for every normalization: points outside
    the grid's sphere count for their nearest grid point, as latent_3d_points counts them; their share is
    ``jsd_outside_share``, logged as a warning when not 0), ``n_generated``, ``n_reference``,
    ``points``, ``normalization``, ``emd`` and ``seconds`` per stage. ``workers`` processes share the EMD
    assignments (:func:`~sdm_core.metrics.pointclouds.pairwise_emd`); the Chamfer queries use every core.
    `executor` (a ``concurrent.futures.Executor`` or a dask Client) computes the Chamfer and EMD matrices
    in blocks on it instead (:func:`~sdm_core.metrics.pointclouds.blocked_matrix`; every pair, the same
    numbers; ``progress=True`` shows a bar per matrix as its blocks finish).
    """
    if emd not in ("exact", "approx", "none"):
        raise InvalidInputError(f"emd must be 'exact', 'approx' or 'none'; got {emd!r}")
    if not len(generated) or not len(reference):
        raise InvalidInputError("both sets need at least one shape")
    gen = _same_size([normalize(c, normalization) for c in generated], points, seed)
    ref = _same_size([normalize(c, normalization) for c in reference], points, seed + 1)
    if gen.shape[1] != ref.shape[1]:
        n = min(gen.shape[1], ref.shape[1])
        gen, ref = _same_size(list(gen), n, seed), _same_size(list(ref), n, seed + 1)
    seconds = {}
    t = time.perf_counter()
    if executor is None:
        report = chamfer_set_metrics(gen, ref)
    else:
        from .pointclouds import pairwise_chamfer

        crr, crg, cgg = (pairwise_chamfer(a, b, executor=executor, progress=progress)
                         for a, b in ((ref, None), (ref, gen), (gen, None)))
        union = len(gen) + len(ref)
        report = {"mmd_cd": minimum_matching_distance(crg.T), "cov_cd": coverage(crg.T),
                  "1nna_cd": one_nna(crr, crg, cgg),
                  "cd_pairs": {"exact": union * (union - 1) // 2, "total": union * (union - 1) // 2}}
    seconds["cd"] = time.perf_counter() - t
    if emd == "none":
        report.update(mmd_emd=None, cov_emd=None, **{"1nna_emd": None})
    else:
        t = time.perf_counter()
        options = {"method": emd, "points": emd_points, "seed": seed, "workers": workers, "executor": executor}
        if executor is not None:
            options["progress"] = progress
        erg = pairwise_emd(ref, gen, **options)
        err, egg = pairwise_emd(ref, **options), pairwise_emd(gen, **options)
        seconds["emd"] = time.perf_counter() - t
        report.update(mmd_emd=minimum_matching_distance(erg.T), cov_emd=coverage(erg.T),
                      **{"1nna_emd": one_nna(err, erg, egg)})
    t = time.perf_counter()
    with warnings.catch_warnings():  # the share outside the grid's sphere is reported instead
        warnings.simplefilter("ignore", JSDRangeWarning)
        report["jsd"] = jsd(gen, ref)
    outside = outside_share(np.concatenate([gen, ref]))
    report["jsd_outside_share"] = outside
    if outside:
        log.warning("JSD: %.1f%% of the points lie outside the grid's sphere of radius 0.5 (normalization %r); "
                    "they count for their nearest grid point, as latent_3d_points counts them", 100 * outside,
                    normalization)
    seconds["jsd"] = time.perf_counter() - t
    report.update(n_generated=len(gen), n_reference=len(ref), points=int(gen.shape[1]),
                  normalization=normalization, emd=emd if emd != "approx" else f"approx ({emd_points}-point subsets)",
                  seed=seed, seconds={k: round(v, 3) for k, v in seconds.items()})
    return report
