"""The refinement entry points: `refine` (a layout), `refine_boxes` (numpy arrays), `refine_many`."""

from __future__ import annotations

import pickle
import threading
import time
from collections.abc import Iterable, Sequence

import numpy as np

from .._defaults import REFINE
from .._executors import as_executor, progress_bar, run_tasks
from .._threads import single_blas_thread
from .._validation import check_array, check_positive
from ..exceptions import InfeasibleError, InvalidInputError, RefinementFailedError, SolverTimeout
from ..structures import Box, EqualLength, Layout, Part, Support, Symmetry
from .backends import get_backend
from .finalize import finalize
from .problem import build_problem
from .result import RefineResult, Status

__all__ = ["refine", "refine_boxes", "refine_many"]


def refine(layout: Layout, *, backend=REFINE.backend, alpha: float = REFINE.alpha, eps: float = REFINE.eps,
           ground_y: float | None = None, time_limit: float = REFINE.time_limit, strict: bool = False,
           bound_pad: float = REFINE.bound_pad, formulation: str = REFINE.formulation, options=None) -> RefineResult:
    """Adjust part boxes so that support, symmetry, equal-length and stability hold (the paper's MIQP).

    Parameters
    ----------
    layout : Layout
    backend : str or SolverBackend, default="auto"
        ``"auto"`` picks the fastest exact backend installed; a name never falls back silently.
    alpha : float, default=10.0
        Weight of size changes against position changes.
    eps : float, default=0.1
        Contact depth band, in units of the supported part's half size (``formulation="paper"`` only;
        an edge with a ``Support.depth`` range keeps that range instead, under either formulation).
    ground_y : float, optional
        Floor height (default: the lowest bottom face of the input).
    time_limit : float, default=60.0
        Seconds for the whole call (formulating, solving, polishing; the conflict search of an infeasible
        layout stops there with a conflict that may not be minimal). Reaching it is the status
        ``time_limit``, not an error. Calls return within 1.5x the limit (benchmarks/RESULTS.md).
    strict : bool, default=False
        Raise InfeasibleError / SolverTimeout / RefinementFailedError instead of returning those statuses.
    bound_pad : float, default=0.25
        Variable bounds: the input's bounding box padded by this many D.
    formulation : {"contact", "paper"}, default="contact"
        ``"contact"``: supported parts touch or overlap their supporters and footprints keep the nesting
        the input has (a convex QP; what real shapes satisfy). ``"paper"``: the paper's MIQP (a band of
        ``eps`` to ``2 eps`` and nested footprints chosen by binaries). docs/refinement.md.
    options : mapping, optional
        Passed to the backend (e.g. SCIP parameters).

    Returns
    -------
    RefineResult

    Examples
    --------
    >>> from sdm_core.datasets import make_chair_layout, perturb
    >>> result = refine(perturb(make_chair_layout(0), seed=0))
    >>> result.status.value, result.max_violation_after < 1e-9
    ('optimal', True)
    >>> round(refine(make_chair_layout(0)).objective, 12)   # a clean layout refines to itself
    0.0
    """
    clock = time.perf_counter
    started = clock()
    time_limit = check_positive(time_limit, "time_limit")
    with single_blas_thread():
        result = _refine(layout, backend, alpha, eps, ground_y, time_limit, bound_pad, formulation, options, started,
                         clock)
    if strict:
        _raise_unless_solved(result)
    return result


def _refine(layout, backend, alpha, eps, ground_y, time_limit, bound_pad, formulation, options, started,
            clock) -> RefineResult:
    problem = build_problem(layout, alpha=alpha, eps=eps, ground_y=ground_y, bound_pad=bound_pad,
                            formulation=formulation)
    solver = get_backend(backend, problem)
    # the limit is for the whole call: the backend gets what formulating left (at least a tenth of it)
    remaining = max(time_limit - (clock() - started), 0.1 * time_limit)
    outcome = solver.solve(problem, time_limit=remaining, options=options or {})
    result = finalize(problem, outcome, solver.name, started=started, clock=clock,
                      deadline=started + time_limit)
    return result


def _raise_unless_solved(result: RefineResult) -> None:
    if result.status is Status.OPTIMAL:
        return
    if result.status is Status.INFEASIBLE:
        raise InfeasibleError(f"{result.message}; drop or relax one of them")
    if result.status is Status.TIME_LIMIT:
        raise SolverTimeout(f"{result.backend} reached the time limit after {result.solve_time:.1f}s "
                            f"(gap {result.gap:.3g}); raise time_limit or choose another backend")
    raise RefinementFailedError(f"{result.backend} failed: {result.message}")


def refine_boxes(centers, half_sizes, *, supports: Sequence = (), symmetries: Sequence = (),
                 equal_length: Sequence | None = None, fixed: dict | None = None, labels: Sequence[str] | None = None,
                 **kwargs) -> RefineResult:
    """`refine` for pipelines that hold numpy boxes: parts are referred to by index.

    Parameters
    ----------
    centers, half_sizes : (n, 3) float
    supports : sequence of (i, j, kind) or (i, j, kind, axis)
        ``i`` supports ``j``; ``i`` may be ``"ground"``.
    symmetries : sequence of (i, j, plane)
        ``plane`` = (a, b, c, d).
    equal_length : sequence of (indices, axis), optional
        Replaces the groups derived from the support graph.
    fixed : dict of int to sequence of FIXABLE ({"center", "half_size"} or one axis: "center.x", ...), optional
    labels : sequence of str, optional
        Part labels (default ``part_<i>``).
    **kwargs
        Passed to :func:`refine` (backend, alpha, eps, ...).

    Returns
    -------
    RefineResult
        Its ``layout`` names parts ``p0, p1, ...`` in input order; ``result.layout.centers`` and
        ``result.layout.half_sizes`` are the refined arrays.

    Examples
    --------
    >>> r = refine_boxes([[0, 0.5, 0], [0, 1.2, 0]], [[0.1, 0.5, 0.1], [0.4, 0.1, 0.4]],
    ...                  supports=[("ground", 0, "below"), (0, 1, "below")])
    >>> r.status.value, round(float(r.layout.centers[1, 1] - r.layout.half_sizes[1, 1]), 4)
    ('optimal', 1.0248)
    """
    centers = check_array(centers, "centers", shape=(-1, 3))
    half_sizes = check_array(half_sizes, "half_sizes", shape=(centers.shape[0], 3))
    n = centers.shape[0]
    names = [f"p{k}" for k in range(n)]
    if labels is not None and len(labels) != n:
        raise InvalidInputError(f"`labels` must have one entry per part ({n}); got {len(labels)}")

    def name(i, where):
        if i == "ground":
            return "ground"
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
            raise InvalidInputError(f"`{where}` must be a part index in [0, {n}) or 'ground'; got {i!r}")
        return names[int(i)]

    parts = [Part(names[k], labels[k] if labels is not None else f"part_{k}",
                  Box.checked(centers[k], half_sizes[k], path=f"parts[{k}]"))
             for k in range(n)]
    support = []
    for k, row in enumerate(supports):
        if len(row) not in (3, 4):
            raise InvalidInputError(f"`supports[{k}]` must be (i, j, kind) or (i, j, kind, axis); got {row!r}")
        support.append(Support(name(row[0], f"supports[{k}][0]"), name(row[1], f"supports[{k}][1]"), row[2],
                               row[3] if len(row) == 4 else None))
    symmetry = []
    for k, row in enumerate(symmetries):
        if len(row) != 3:
            raise InvalidInputError(f"`symmetries[{k}]` must be (i, j, plane); got {row!r}")
        symmetry.append(Symmetry((name(row[0], f"symmetries[{k}][0]"), name(row[1], f"symmetries[{k}][1]")), row[2]))
    groups = None
    if equal_length is not None:
        groups = [EqualLength(tuple(name(i, f"equal_length[{k}]") for i in members), axis)
                  for k, (members, axis) in enumerate(equal_length)]
    fixed_names = {name(i, "fixed"): list(attrs) for i, attrs in (fixed or {}).items()}
    layout = Layout(parts, support, symmetry, equal_length=groups, fixed=fixed_names)
    return refine(layout, **kwargs)


_BATCH: tuple = ()  # (layouts, kwargs) of the refine_many call in progress: forked workers inherit it
_BATCH_LOCK = threading.Lock()


def _refine_chunk(bounds: tuple[int, int]) -> list:
    """Refine layouts[lo:hi] of the inherited batch; send back what :func:`_shipped` makes of the results."""
    layouts, kwargs = _BATCH
    out = []
    for layout in layouts[bounds[0]:bounds[1]]:
        result = refine(layout, **kwargs)
        out.append(_shipped(result))
    return out


def _shipped(result: RefineResult) -> tuple:
    """`result` as it goes back to the caller's process: without layouts (the caller has the inputs) and
    with the refined boxes as two arrays (pickling whole layouts cost more than refining them)."""
    boxes = None if result.layout is None else (result.layout.centers, result.layout.half_sizes)
    object.__setattr__(result, "input_layout", None)
    object.__setattr__(result, "layout", None)
    return result, boxes


def _refine_payload_chunk(payload: bytes, kwargs: dict) -> bytes:
    """Refine the layouts of `payload` (what :func:`_pack` made: boxes and relations, no meshes) in another
    process; returns, pickled, what :func:`_refine_chunk` returns. A layout that raises is an ``error``
    result of its own (the others go on)."""
    out = []
    for layout in _unpack(payload):
        try:
            result = refine(layout, **kwargs)
        except Exception as err:  # a bad layout among good ones: reported per item, never the whole task
            out.append((_failed(layout, f"{type(err).__name__}: {err}"), None))
            continue
        out.append(_shipped(result))
    return pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)


def _failed(layout, message: str) -> RefineResult:
    """An ``error`` result for a layout no refinement ran on (its task failed, or it raised)."""
    return RefineResult(status=Status.ERROR, layout=None, input_layout=layout, objective=float("nan"),
                        bound=float("nan"), gap=float("nan"), branch={}, violations_before={}, violations_after={},
                        bound_active=(), backend="", solve_time=0.0, total_time=0.0, nodes=None, message=message)


def _without_meshes(layout: Layout) -> Layout:
    """`layout` as it is sent to another process: boxes and relations, without the parts' meshes and
    the free-form ``extra`` fields (refinement reads neither; the results are put back on the caller's
    own layouts)."""
    if all(p.mesh is None and not p.extra for p in layout.parts) and not layout.extra:
        return layout
    return layout.replace(parts=[Part(p.name, p.label, p.box) for p in layout.parts], extra={})


def _relations_key(layout: Layout):
    """What layouts of one kind share: everything refinement reads but the boxes (symmetry planes and
    their offsets included)."""
    return (tuple((p.name, p.label) for p in layout.parts), layout.support,
            tuple((s.parts, tuple(s.plane.tolist())) for s in layout.symmetry),  # Symmetry compares by identity
            None if layout.equal_length is None else tuple((g.parts, g.axis) for g in layout.equal_length),
            tuple(sorted(layout.fixed.items())), layout.category)


def _pack(layouts: list) -> bytes:
    """A chunk for another process, compact: each kind of layout once (without meshes and boxes that
    matter) and every layout's boxes as two arrays per kind. Pickled here, in-band: a dask Client
    serializes the objects of a task argument with one frame per numpy array, which cost more than
    refining them (1000 chairs: 8.8 s through dask against 2.3 s as bytes)."""
    kinds: dict = {}
    order = []
    for k, layout in enumerate(layouts):
        key = _relations_key(layout)
        if key not in kinds:
            kinds[key] = (_without_meshes(layout), [])
        kinds[key][1].append(k)
        order.append(key)
    groups = []
    for template, members in kinds.values():
        centers = np.stack([layouts[k].centers for k in members])
        halves = np.stack([layouts[k].half_sizes for k in members])
        groups.append((template, np.asarray(members), centers, halves))
    return pickle.dumps((len(layouts), groups), protocol=pickle.HIGHEST_PROTOCOL)


def _unpack(payload: bytes) -> list:
    """The layouts :func:`_pack` packed, in their order."""
    n, groups = pickle.loads(payload)
    layouts = [None] * n
    for template, members, centers, halves in groups:
        for k, c, h in zip(members, centers, halves):
            layouts[k] = template.with_boxes(c, h, allow_degenerate=True)
    return layouts


def _refine_on(executor, layouts: list, chunksize: int, kwargs: dict, bar) -> list[RefineResult]:
    """The chunks of `layouts` refined on `executor` (:func:`~sdm_core._executors.run_tasks`: a chunk
    whose task fails twice has each of its layouts reported as an ``error`` with the reason). Each
    chunk's results are put on the caller's layouts as it comes back, while the others are worked on."""
    chunks = [(lo, min(lo + chunksize, len(layouts))) for lo in range(0, len(layouts), chunksize)]
    done: list = [None] * len(chunks)

    def finished(k: int, ok: bool, value) -> None:
        lo, hi = chunks[k]
        items = pickle.loads(value) if ok else [(_failed(layout, value), None) for layout in layouts[lo:hi]]
        done[k] = _rebuild(layouts[lo:hi], items)
        bar.update(hi - lo)

    run_tasks(executor, _refine_payload_chunk, (_pack(layouts[lo:hi]) for lo, hi in chunks), kwargs, done=finished)
    return [result for part in done for result in part]


def refine_many(layouts: Iterable[Layout], *, workers: int = 1, chunksize: int = 64, executor=None,
                progress: bool = False, **kwargs) -> list[RefineResult]:
    """Refine many layouts, over a process pool when ``workers > 1`` or on `executor` (results in input order).

    Without `executor`, workers are forked and inherit the layouts (nothing is pickled to them) and the
    parent's cache of problem structures; layouts of one structure reuse its matrices and QP
    factorization. Each worker refines `chunksize` layouts per task and sends back the refined boxes as
    arrays. With `executor` (any ``concurrent.futures.Executor``, or a ``dask.distributed.Client``: an
    existing cluster), chunks of layouts without their meshes go to it; a failed task is retried once, then
    its layouts are reported as ``error`` results, never losing the others. What goes out is compact:
    each kind of layout (parts and relations) once per chunk and the boxes as arrays; what comes back is
    statuses, reports and the refined boxes. ``progress=True`` shows a bar that moves as chunks finish.
    `kwargs` go to :func:`refine` (``strict`` is not allowed here: statuses are returned per layout).
    """
    global _BATCH
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"`workers` must be an integer >= 1; got {workers!r}")
    if isinstance(chunksize, bool) or not isinstance(chunksize, int) or chunksize < 1:
        raise InvalidInputError(f"`chunksize` must be an integer >= 1; got {chunksize!r}")
    if kwargs.get("strict"):
        raise InvalidInputError("`strict` must be False in refine_many; check each result's status instead")
    layouts = list(layouts)
    if executor is not None:
        executor = as_executor(executor)
        with progress_bar(progress, len(layouts), desc="refine", unit="layout") as bar:
            return _refine_on(executor, layouts, chunksize, kwargs, bar)
    import multiprocessing as mp

    context = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    if workers == 1 or len(layouts) < 2 or context is None:
        # (no fork: one process; spawned workers would re-import and pickle everything)
        with progress_bar(progress, len(layouts), desc="refine", unit="layout") as bar:
            out = []
            for layout in layouts:
                out.append(refine(layout, **kwargs))
                bar.update(1)
            return out
    chunks = [(lo, min(lo + chunksize, len(layouts))) for lo in range(0, len(layouts), chunksize)]
    # one batch at a time per process: the workers read it from the module global
    with _BATCH_LOCK, progress_bar(progress, len(layouts), desc="refine", unit="layout") as bar:
        _BATCH = (layouts, kwargs)
        try:
            with context.Pool(processes=workers) as pool:
                results = []
                # in order, as they finish; each chunk's layouts are rebuilt here while the workers go on
                for (lo, hi), part in zip(chunks, pool.imap(_refine_chunk, chunks, chunksize=1)):
                    results += _rebuild(layouts[lo:hi], part)
                    bar.update(len(part))
        finally:
            _BATCH = ()
    return results


def _rebuild(layouts: list, items: list) -> list[RefineResult]:
    """Results with their input layouts and refined layouts (the refined boxes on the caller's layouts,
    meshes and all) put back."""
    results = []
    for layout, (result, boxes) in zip(layouts, items):
        object.__setattr__(result, "input_layout", layout)
        if boxes is not None:
            object.__setattr__(result, "layout", layout.with_boxes(*boxes, allow_degenerate=True))
        results.append(result)
    return results
