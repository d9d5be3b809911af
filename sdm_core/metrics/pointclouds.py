"""Distances between point clouds: Chamfer (CD) and Earth mover's (EMD), one pair or all pairs of two sets.

Conventions (those of the common public implementations, latent_3d_points and PointFlow):

- **CD** of clouds ``a`` (n, 3) and ``b`` (m, 3): ``mean_i min_j |a_i - b_j|^2 + mean_j min_i |a_i - b_j|^2``
  (squared distances, the two means summed, not halved).
- **EMD** of equal-size clouds: ``min over bijections pi of mean_i |a_i - b_pi(i)|`` (unsquared distances,
  averaged over the points). ``emd_exact`` solves the assignment exactly
  (:func:`scipy.optimize.linear_sum_assignment`); ``emd_approx`` is an *approximation*: the exact
  assignment between seeded random subsets of ``points`` points of each cloud (unbiased in expectation
  for the subset distribution, biased upward against the full EMD because a smaller subset matches less
  closely; the bias is measured in benchmarks/metrics.py). Nothing approximate is ever called exact.

All-pairs matrices are computed without ever holding a full pairwise distance matrix of two sets: one
KD-tree per cloud, queried with every point of the other set at once (chunked), in float64.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import InvalidInputError

__all__ = ["chamfer", "emd_approx", "emd_exact", "pairwise_chamfer", "pairwise_emd"]

_QUERY_CHUNK = 1 << 19  # points per KD-tree query call (bounds the temporaries to a few MB)


def _cloud(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise InvalidInputError(f"{name} must be an (n, 3) array of points with n >= 1; got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr


def _clouds(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InvalidInputError(f"{name} must be an (N, n, 3) array of N >= 1 clouds of n points; got shape "
                                f"{arr.shape} (resample the clouds to one point count first)")
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr


def chamfer(a, b) -> float:
    """The Chamfer distance of two clouds (squared nearest distances, both means summed)."""
    from scipy.spatial import cKDTree

    a, b = _cloud(a, "a"), _cloud(b, "b")
    da = cKDTree(b).query(a)[0]
    db = cKDTree(a).query(b)[0]
    return float(np.mean(da * da) + np.mean(db * db))


def _nearest_means(trees, points: np.ndarray, workers: int) -> np.ndarray:
    """(len(trees), N) mean squared distance from each cloud of `points` (N, n, 3) to each tree's cloud."""
    n_clouds, n = points.shape[:2]
    flat = points.reshape(-1, 3)
    out = np.empty((len(trees), n_clouds))
    for k, tree in enumerate(trees):
        d2 = np.empty(len(flat))
        for start in range(0, len(flat), _QUERY_CHUNK):
            d = tree.query(flat[start:start + _QUERY_CHUNK], workers=workers)[0]
            d2[start:start + _QUERY_CHUNK] = d * d
        out[k] = d2.reshape(n_clouds, n).mean(axis=1)
    return out


def pairwise_chamfer(A, B=None, *, workers: int = -1) -> np.ndarray:
    """(N, M) Chamfer distances between the clouds of `A` (N, n, 3) and `B` (M, m, 3) (``B=None``: `A`
    against itself, each tree built once). `workers` threads per KD-tree query (-1: all cores)."""
    from scipy.spatial import cKDTree

    A = _clouds(A, "A")
    trees_a = [cKDTree(c) for c in A]
    if B is None:
        to_a = _nearest_means(trees_a, A, workers)  # [j, i]: mean d(A_i -> A_j)^2
        return to_a.T + to_a
    B = _clouds(B, "B")
    trees_b = [cKDTree(c) for c in B]
    a_to_b = _nearest_means(trees_b, A, workers)  # [j, i]: A_i -> B_j
    b_to_a = _nearest_means(trees_a, B, workers)  # [i, j]: B_j -> A_i
    return a_to_b.T + b_to_a


def emd_exact(a, b) -> float:
    """The exact EMD of two clouds of the same size (mean unsquared distance of the optimal matching)."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    a, b = _cloud(a, "a"), _cloud(b, "b")
    if len(a) != len(b):
        raise InvalidInputError(f"EMD needs clouds of the same size; got {len(a)} and {len(b)} points "
                                "(resample them to one count)")
    cost = cdist(a, b)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean())


def emd_approx(a, b, *, points: int = 512, seed: int = 0) -> float:
    """An APPROXIMATE EMD: the exact EMD between seeded random subsets of `points` points of each cloud
    (the same subset indices for a given seed and size). Biased upward against :func:`emd_exact`."""
    a, b = _cloud(a, "a"), _cloud(b, "b")
    if len(a) != len(b):
        raise InvalidInputError(f"EMD needs clouds of the same size; got {len(a)} and {len(b)} points")
    if len(a) <= points:
        return emd_exact(a, b)
    rng = np.random.default_rng(seed)
    return emd_exact(a[rng.choice(len(a), points, replace=False)], b[rng.choice(len(b), points, replace=False)])


_POOL_SETS: tuple = ()  # (A, B, method, points, seed) in a pool worker, set once by its initializer


def _init_pool(A, B, method, points, seed) -> None:
    global _POOL_SETS
    _POOL_SETS = (A, B, method, points, seed)


def _one_emd(a, b, method: str, points: int, seed: int) -> float:
    return emd_exact(a, b) if method == "exact" else emd_approx(a, b, points=points, seed=seed)


def _emd_row(task) -> tuple[int, list, np.ndarray]:
    i, columns = task
    A, B, method, points, seed = _POOL_SETS
    return i, columns, np.array([_one_emd(A[i], B[j], method, points, seed) for j in columns])


def _worker_count(workers) -> int:
    import os

    if isinstance(workers, bool) or not isinstance(workers, int) or workers == 0 or workers < -1:
        raise InvalidInputError(f"workers must be a positive number of processes or -1 (all cores); got {workers!r}")
    return (os.cpu_count() or 1) if workers == -1 else workers


def pairwise_emd(A, B=None, *, method: str = "exact", points: int = 512, seed: int = 0,
                 workers: int = 1) -> np.ndarray:
    """(N, M) EMDs between the clouds of `A` and `B` (``B=None``: `A` against itself, symmetric, zero
    diagonal). ``method`` is "exact" or "approx" (see :func:`emd_approx`). Each assignment is one
    single-threaded solve; ``workers`` > 1 spreads the rows over that many processes (-1: one per core),
    with the same values as one process."""
    if method not in ("exact", "approx"):
        raise InvalidInputError(f"EMD method must be 'exact' or 'approx'; got {method!r}")
    workers = _worker_count(workers)
    A = _clouds(A, "A")
    same = B is None
    B = A if same else _clouds(B, "B")
    if A.shape[1] != B.shape[1]:
        raise InvalidInputError(f"EMD needs clouds of the same size; the sets have {A.shape[1]} and {B.shape[1]} "
                                "points per cloud")
    tasks = [(i, list(range(i + 1 if same else 0, len(B)))) for i in range(len(A))]
    tasks = [t for t in tasks if t[1]]
    out = np.zeros((len(A), len(B)))
    if workers == 1 or len(tasks) < 2:
        results = [(i, columns, np.array([_one_emd(A[i], B[j], method, points, seed) for j in columns]))
                   for i, columns in tasks]
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        # longest rows first (the within-set matrix's rows shrink), so the workers finish together
        tasks.sort(key=lambda t: -len(t[1]))
        with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=context, initializer=_init_pool,
                                 initargs=(A, B, method, points, seed)) as pool:
            results = list(pool.map(_emd_row, tasks))
    for i, columns, values in results:
        out[i, columns] = values
        if same:
            out[columns, i] = values
    return out
