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
KD-tree per cloud, queried with every point of the other set at once (chunked), in float64. What the set
metrics need of them, each cloud's nearest cloud per set, :func:`nearest_chamfer` finds exactly without
computing every pair (a branch and bound on lower bounds from groups of points; the same numbers).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .._executors import as_executor, progress_bar, run_tasks
from ..exceptions import InvalidInputError, SdmError

__all__ = ["blocked_matrix", "chamfer", "emd_approx", "emd_exact", "nearest_chamfer", "pairwise_chamfer",
           "pairwise_emd"]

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


def _cloud_means(tree, clouds: np.ndarray, workers: int = 1) -> np.ndarray:
    """(N,) mean squared distance from the points of each cloud of `clouds` (N, n, 3) to `tree`'s cloud, the
    queries chunked. Every Chamfer value of this module is a sum of two of these (hence bit-identical)."""
    flat = clouds.reshape(-1, 3)
    d2 = np.empty(len(flat))
    for start in range(0, len(flat), _QUERY_CHUNK):
        d = tree.query(flat[start:start + _QUERY_CHUNK], workers=workers)[0]
        d2[start:start + _QUERY_CHUNK] = d * d
    return d2.reshape(clouds.shape[:2]).mean(axis=1)


def _nearest_means(trees, points: np.ndarray, workers: int) -> np.ndarray:
    """(len(trees), N) mean squared distance from each cloud of `points` (N, n, 3) to each tree's cloud."""
    return np.stack([_cloud_means(tree, points, workers) for tree in trees])


def pairwise_chamfer(A, B=None, *, workers: int = -1, executor=None, block: int = 32,
                     progress: bool = False) -> np.ndarray:
    """(N, M) Chamfer distances between the clouds of `A` (N, n, 3) and `B` (M, m, 3) (``B=None``: `A`
    against itself, each tree built once). `workers` threads per KD-tree query (-1: all cores).
    `executor` (a ``concurrent.futures.Executor`` or a dask Client) computes the matrix in blocks of
    `block` x `block` clouds, one task each (:func:`blocked_matrix`; the same values; ``progress``: a bar
    over the blocks)."""
    from scipy.spatial import cKDTree

    if executor is not None:
        return blocked_matrix("chamfer", A, B, executor=executor, block=block, progress=progress)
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


def _groups(clouds: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each cloud's points cut into groups of at most `size` points by median splits along the widest axis
    (a balanced k-d partition): centres (M, k, 3), the group of every point (M, n) and every point's
    distance to its group's centre (M, n). The segment lengths depend on n only, so every split runs on
    all clouds at once."""
    m, n = clouds.shape[:2]
    rows = np.arange(m)[:, None]
    group = np.empty((m, n), dtype=np.int64)
    segments, k = [np.broadcast_to(np.arange(n), (m, n))], 0
    while segments:
        idx = segments.pop()  # (m, length): point indices of one segment of every cloud
        if idx.shape[1] <= size:
            group[rows, idx] = k
            k += 1
            continue
        p = clouds[rows, idx]
        axis = np.argmax(p.max(axis=1) - p.min(axis=1), axis=1)
        order = np.take_along_axis(idx, np.argsort(p[np.arange(m), :, axis], axis=1, kind="stable"), axis=1)
        half = idx.shape[1] // 2
        segments += [order[:, :half], order[:, half:]]
    counts = np.stack([np.bincount(g, minlength=k) for g in group])
    centres = np.stack([np.stack([np.bincount(g, weights=c[:, a], minlength=k) for a in range(3)], axis=1)
                        for g, c in zip(group, clouds)]) / counts[..., None]
    radius = np.linalg.norm(clouds - np.take_along_axis(centres, group[..., None], axis=1), axis=2)
    return centres, group, radius


def _per_target(pairs, job, pool) -> dict:
    """Run ``job(t, sources)`` -> {(s, t): value} for every target cloud t of the (s, t) pairs, the targets
    spread over the threads of `pool` (each KD-tree query single-threaded: the GIL is released while it
    runs, and no threads are started per query)."""
    by_target = {}
    for s, t in pairs:
        by_target.setdefault(t, []).append(s)
    out = {}
    for part in pool.map(lambda item: job(*item), by_target.items()):
        out.update(part)
    return out


def _directed_bounds(trees, grouping, pairs, pool) -> dict:
    """{(s, t): a lower bound of the mean over cloud s's points of the squared distance to cloud t}: for a
    point a in the group of centre c, d(a, t) >= d(c, t) - |a - c|; one query of the centres per target."""
    centres, member, radius = grouping

    def job(t, sources):
        d = trees[t].query(centres[sources].reshape(-1, 3))[0].reshape(len(sources), -1)
        gap = np.maximum(np.take_along_axis(d, member[sources], axis=1) - radius[sources], 0.0)
        return dict(zip(((s, t) for s in sources), np.mean(gap * gap, axis=1)))

    return _per_target(pairs, job, pool)


def _directed_means(trees, clouds: np.ndarray, pairs, pool) -> dict:
    """{(s, t): mean over the points of cloud s of the squared distance to cloud t} for the (s, t) pairs,
    one KD-tree query per target cloud, as :func:`pairwise_chamfer` computes them."""

    def job(t, sources):
        return dict(zip(((s, t) for s in sources), _cloud_means(trees[t], clouds[sources])))

    return _per_target(pairs, job, pool)


def nearest_chamfer(clouds, groups, *, workers: int = -1, group_sizes=(16, 4), candidates: int = 3) -> dict:
    """For every cloud and every group of clouds, the nearest other cloud of that group by Chamfer distance,
    exactly, without computing every pair (what MMD, COV and 1-NNA need from the all-pairs matrices).

    A branch and bound on exact values. Lower bounds: a cloud's points are cut into groups of at most
    ``group_sizes[0]`` points (median splits); for a point a of the group of centre c, d(a, B) >= d(c, B)
    - |a - c|, so the centres' nearest distances bound the directed mean from below at a fraction of the
    queries. The ``candidates`` pairs of lowest bound per cloud and group are computed exactly, which
    bounds every minimum from above; pairs whose lower bound exceeds both upper bounds they matter for are
    dropped, the rest get the tighter bound of the next group size, and the survivors of the last are
    computed exactly. A pair at the minimum always has its bound at or below it, so the minima are exact,
    and ties resolve to the first index as ``argmin`` over the full matrix does. The values are the same
    floating-point numbers :func:`pairwise_chamfer` gives (the same queries and means).

    Parameters
    ----------
    clouds : (M, n, 3) array
    groups : (M,) ints in 0..g-1, the group of every cloud
    workers : threads running the KD-tree queries (-1: one per core)
    group_sizes : points per bounding group, coarse to fine
    candidates : exact pairs per cloud and group that set the upper bounds

    Returns
    -------
    dict
        ``min`` (M, g): the smallest Chamfer distance from each cloud to another cloud of each group (inf
        when the group holds no other cloud); ``argmin`` (M, g): that cloud's index (-1 when none);
        ``pairs_exact`` and ``pairs_total``: unordered pairs computed exactly and in all.
    """

    X = _clouds(clouds, "clouds")
    labels = np.asarray(groups)
    if labels.shape != (len(X),) or not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0:
        raise InvalidInputError(f"groups must be one integer >= 0 per cloud ({len(X)}); got {labels!r}")
    sizes = tuple(group_sizes)
    if not sizes or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in sizes) or candidates < 1:
        raise InvalidInputError(f"group_sizes must be integers >= 1 and candidates >= 1; got {group_sizes!r} and "
                                f"{candidates!r}")
    m, g = len(X), int(labels.max()) + 1
    with ThreadPoolExecutor(_worker_count(workers, "threads")) as pool:
        return _nearest(X, labels, m, g, pool, sizes, candidates)


def _nearest(X, labels, m: int, g: int, pool, sizes, candidates: int) -> dict:
    from scipy.spatial import cKDTree

    trees = [cKDTree(c) for c in X]
    upper_pairs = [(s, t) for s in range(m) for t in range(s + 1, m)]
    lower = np.zeros((m, m))
    exact = np.full((m, m), np.nan)

    def tighten(pairs, size) -> None:  # lower[s, t] = max(lower, the bound of this group size), both ways
        bounds = _directed_bounds(trees, _groups(X, size), list(pairs) + [(t, s) for s, t in pairs], pool)
        for s, t in pairs:
            value = max(lower[s, t], (bounds[(s, t)] + bounds[(t, s)]) * (1.0 - 1e-9))  # rounding margin
            lower[s, t] = lower[t, s] = value

    def compute(pairs) -> None:
        todo = sorted({(min(s, t), max(s, t)) for s, t in pairs if np.isnan(exact[s, t])})
        means = _directed_means(trees, X, todo + [(t, s) for s, t in todo], pool)
        for s, t in todo:
            exact[s, t] = exact[t, s] = means[(s, t)] + means[(t, s)]

    def restricted(values) -> list:  # per group: (M, M) with inf outside the group's columns and on the diagonal
        out = []
        for k in range(g):
            v = np.where((labels == k)[None] & ~np.isnan(values), values, np.inf)
            np.fill_diagonal(v, np.inf)
            out.append(v)
        return out

    tighten(upper_pairs, sizes[0])
    first = []
    for k, v in enumerate(restricted(lower)):
        best = np.argsort(v, axis=1, kind="stable")[:, :candidates]
        first += [(s, int(t)) for s in range(m) for t in best[s] if t != s and labels[t] == k]
    compute(first)
    upper = np.stack([v.min(axis=1) for v in restricted(exact)], axis=1)
    alive = upper_pairs
    for level, size in enumerate(sizes):
        if level:
            tighten(alive, size)
            # the new bounds pick better candidates: computing them lowers the upper bounds further
            bounded = np.full((m, m), np.inf)
            for s, t in alive:
                bounded[s, t] = bounded[t, s] = lower[s, t]
            picks = []
            for v in restricted(bounded):
                best = np.argsort(v, axis=1, kind="stable")[:, :candidates]
                picks += [(s, int(t)) for s in range(m) for t in best[s] if np.isfinite(v[s, t])]
            compute(picks)
            upper = np.stack([v.min(axis=1) for v in restricted(exact)], axis=1)
        # (s, t) can hold the minimum of s over t's group or of t over s's group
        alive = [(s, t) for s, t in alive if np.isnan(exact[s, t])
                 and (lower[s, t] <= upper[s, labels[t]] or lower[s, t] <= upper[t, labels[s]])]
    compute(alive)
    out_min = np.full((m, g), np.inf)
    out_arg = np.full((m, g), -1)
    for k, v in enumerate(restricted(exact)):
        out_min[:, k] = v.min(axis=1)
        out_arg[:, k] = np.where(np.isfinite(out_min[:, k]), v.argmin(axis=1), -1)
    done = int(np.count_nonzero(~np.isnan(exact[np.triu_indices(m, 1)])))
    return {"min": out_min, "argmin": out_arg, "pairs_exact": done, "pairs_total": m * (m - 1) // 2}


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


def _worker_count(workers, unit: str = "processes") -> int:
    """`workers` as a count: a positive integer, or -1 for one per core."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers == 0 or workers < -1:
        raise InvalidInputError(f"workers must be a positive number of {unit} or -1 (all cores); got {workers!r}")
    return (os.cpu_count() or 1) if workers == -1 else workers


def pairwise_emd(A, B=None, *, method: str = "exact", points: int = 512, seed: int = 0,
                 workers: int = 1, executor=None, block: int = 8, progress: bool = False) -> np.ndarray:
    """(N, M) EMDs between the clouds of `A` and `B` (``B=None``: `A` against itself, symmetric, zero
    diagonal). ``method`` is "exact" or "approx" (see :func:`emd_approx`). Each assignment is one
    single-threaded solve; ``workers`` > 1 spreads the rows over that many processes (-1: one per core),
    with the same values as one process. `executor` (a ``concurrent.futures.Executor`` or a dask
    Client) solves blocks of `block` x `block` pairs, one task each (:func:`blocked_matrix`; ``progress``:
    a bar over the blocks)."""
    if method not in ("exact", "approx"):
        raise InvalidInputError(f"EMD method must be 'exact' or 'approx'; got {method!r}")
    if executor is not None:
        A = _clouds(A, "A")
        if B is not None:
            B = _clouds(B, "B")
            if A.shape[1] != B.shape[1]:
                raise InvalidInputError(f"EMD needs clouds of the same size; the sets have {A.shape[1]} and "
                                        f"{B.shape[1]} points per cloud")
        return blocked_matrix("emd", A, B, executor=executor, block=block,
                              options={"method": method, "points": points, "seed": seed}, progress=progress)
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


def blocked_matrix(kind: str, A, B=None, *, executor, block: int, options: dict | None = None,
                   progress: bool = False) -> np.ndarray:
    """The pairwise ``"chamfer"`` or ``"emd"`` matrix of `A` and `B` (``B=None``: `A` against itself) as
    blocks of `block` x `block` clouds on `executor`, one task per block (only the blocks on and above the
    diagonal for one set). A task carries its two blocks of clouds as arrays and returns its block.
    The values equal the one-process matrix's (the same kernels per pair). A block whose task fails twice
    raises an SdmError naming the block and the cause: a metric cannot be reported without all pairs.
    ``progress=True`` shows a bar over the blocks as they finish (when tqdm is installed)."""
    if isinstance(block, bool) or not isinstance(block, int) or block < 1:
        raise InvalidInputError(f"`block` must be an integer >= 1; got {block!r}")
    A = _clouds(A, "A")
    same = B is None
    B = A if same else _clouds(B, "B")
    executor = as_executor(executor)
    rows = [(lo, min(lo + block, len(A))) for lo in range(0, len(A), block)]
    cols = [(lo, min(lo + block, len(B))) for lo in range(0, len(B), block)]
    pairs = [(r, c) for i, r in enumerate(rows) for j, c in enumerate(cols) if not same or j >= i]
    payloads = [(A[r[0]:r[1]], None if same and r == c else B[c[0]:c[1]]) for r, c in pairs]
    with progress_bar(progress, len(pairs), desc=f"{kind} blocks", unit="block") as bar:
        outcomes = run_tasks(executor, _block_task, payloads, kind, options or {},
                             done=lambda k, ok, value: bar.update(1))
    out = np.zeros((len(A), len(B)))
    for (r, c), (ok, value) in zip(pairs, outcomes):
        if not ok:
            raise SdmError(f"the {kind} block of rows {r[0]}-{r[1] - 1} and columns {c[0]}-{c[1] - 1}: {value}; "
                           "no metric without every pair (run again, or without the executor)")
        out[r[0]:r[1], c[0]:c[1]] = value
        if same:
            out[c[0]:c[1], r[0]:r[1]] = value.T
    return out


def _block_task(payload: tuple, kind: str, options: dict) -> np.ndarray:
    """One block of a pairwise matrix, in a task: `a` against `b` (None: `a` against itself, symmetric,
    zero diagonal), with the kernels of the one-process matrices."""
    a, b = payload
    if kind == "chamfer":
        return pairwise_chamfer(a, b, workers=1)
    return pairwise_emd(a, b, workers=1, **options)
