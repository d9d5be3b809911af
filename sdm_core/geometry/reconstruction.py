"""Vertex positions from deformation features: one Laplacian solve with a solver built once per template.

The positions ``q`` solve ``L q = b`` where ``L`` is the template's cotangent Laplacian and
``b_k = sum_j w_kj (T_k + T_j)(p_k - p_j) / 2`` collects the deformation gradients ``T = R S`` rebuilt
from the features. ``L`` depends only on the template, so its solver (vertex 0 pinned: the solution is
defined up to translation) is built once and reused for every part of every shape, with the parts of a
batch as right-hand sides of one solve. The built-in templates are cubes whose faces are regular grids,
and their system is solved by sine transforms on the faces (``sdm_core.geometry._poisson``, exact; with a
chunk of parts per core, 2.4x SuperLU's path at 19.2K, RESULTS.md "Generation"); any other template by
SuperLU's factor.
"""

from __future__ import annotations

import contextlib
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .._extras import require
from .._threads import single_blas_thread
from ..exceptions import InvalidInputError
from ..structures.box import Box
from ._operators import template_operators
from .features import N_FEATURES, check_features, feature_array, gradient_columns
from .template import Template, get_template

__all__ = ["SOLVERS", "bounds", "carry_mesh", "map_between_boxes", "place_in_box", "reconstruct"]

#: the solvers of the reconstruction's Laplacian system (``"auto"`` takes the first that applies)
SOLVERS = ("sine", "superlu")
#: parts per solve: 24 right-hand sides is where SuperLU's multi-column solve is fastest per column
_CHUNK = 8
#: parts per solve with the sine-transform solver: at most _CHUNK_SINE; a batch is split between the cores
#: down to chunks of _CHUNK_SINE_MIN (smaller chunks cost more than the second core gives: 11 parts in two
#: chunks 3.6 ms per part, in one 3.2)
_CHUNK_SINE = 32
_CHUNK_SINE_MIN = 16


def reconstruct(features, *, template="19.2k", boxes=None, fit: str = "center", threads: int | None = None,
                solver: str = "auto") -> np.ndarray:
    """Vertex positions of the template deformed by `features`.

    Parameters
    ----------
    features : (V, 9) or (B, V, 9) float
        As :func:`~sdm_core.geometry.features.extract_features` returns them. float32 (a network's output)
        is converted to float64 block by block, without a float64 copy of the whole batch; a view of a
        channel-major ``(9, V, B)`` array is read in place.
    template : Template or resolution, default "19.2k"
    boxes : Box or sequence of Box, optional
        Where to put each result (one per batch item). Without boxes the result is centred at the origin.
    fit : {"center", "scale"}, default "center"
        ``"center"`` moves the mesh's bounding-box centre onto the box centre (the features carry the size);
        ``"scale"`` also scales each axis so that the mesh fills the box exactly (after a refinement has
        changed the box).
    threads : int, optional
        Chunks of parts solved at the same time (default: one per core this process may use). The results
        do not depend on it: with ``"sine"`` every chunk runs on one BLAS thread, whatever the BLAS's own
        setting (2 chunks on one BLAS thread each are 1.9x one chunk on a 2-thread BLAS here, whose threads
        only compete). The limit is process-wide while the call runs (``sdm_core._threads``).
    solver : {"auto", "sine", "superlu"}, default "auto"
        How the Laplacian system is solved; both are exact (they agree to rounding). ``"sine"``: the
        template's cube faces by sine transforms and its edges by a dense Schur complement, for the
        built-in templates; ``"superlu"``: the sparse LU factor, for any template. ``"auto"`` takes
        ``"sine"`` when the template allows it.

    Returns
    -------
    (V, 3) or (B, V, 3) float

    Raises
    ------
    InvalidInputError
        For features of another shape or with NaN or inf, boxes of another count, an unknown `solver`,
        ``solver="sine"`` on a template without the grid's stencil, or `threads` below 1.

    Examples
    --------
    >>> from sdm_core.geometry.features import extract_features
    >>> tpl = get_template("4.8k")
    >>> stretched = tpl.vertices * [2.0, 1.0, 0.5]
    >>> out = reconstruct(extract_features(stretched, template=tpl), template=tpl)
    >>> bool(np.allclose(out, stretched))
    True

    Notes
    -----
    Per batch: Rodrigues' formula per vertex, one sparse product and the solve of ``3B`` right-hand sides
    with the solver built once per template; at 19.2K triangles about 0.6-1.0 ms per part on 2 cores, by the
    machine's phase (RESULTS.md "Generation").
    """
    if solver not in ("auto", *SOLVERS):
        choices = ", ".join(repr(name) for name in ("auto", *SOLVERS))
        raise InvalidInputError(f"solver must be one of {choices}; got {solver!r}")
    tpl = template if isinstance(template, Template) else get_template(template)
    ops = template_operators(tpl)
    if solver == "sine" and ops.poisson is None:
        raise InvalidInputError(f"solver='sine' needs a template whose cube faces carry the grid's 5-point "
                                f"stencil; the {tpl.name} template does not: use solver='superlu' or 'auto'")
    sine = ops.poisson is not None and solver != "superlu"
    f = feature_array(features)  # float32 stays float32: the solve converts it block by block
    single = f.ndim == 2
    if single:
        f = f[None]
    v_count = tpl.n_vertices
    if f.ndim != 3 or f.shape[1:] != (v_count, N_FEATURES):
        raise InvalidInputError(f"features must have shape ({v_count}, 9) or (B, {v_count}, 9) for the "
                                f"{tpl.name} template; got {np.shape(features)}")
    check_features(f)
    n_batch = len(f)
    pos = np.empty((n_batch, v_count, 3))
    n_cpu = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    size = min(_CHUNK_SINE, max(_CHUNK_SINE_MIN, -(-n_batch // n_cpu))) if sine else _CHUNK
    vertex = ops.poisson.order + 1 if sine else None  # the solver's rows as template vertices

    def solve(start: int) -> None:
        chunk = f[start:start + size]
        cols = gradient_columns(chunk)  # row 3v + s, column r B + b: T_b[v][r, s]
        out = pos[start:start + size]
        if not sine:
            q = np.zeros((v_count, 3 * len(chunk)))
            q[1:] = ops.pinned_laplacian.solve(np.asfortranarray((ops.rhs_from_gradients @ cols)[1:]))
            q -= 0.5 * (q.min(axis=0) + q.max(axis=0))  # bounding-box centre at the origin, per part and axis
            out[:] = q.reshape(v_count, 3, len(chunk)).transpose(2, 0, 1)
            return
        rhs = ops.rhs_ordered @ cols  # rows in the solver's order: the system is never gathered or scattered
        n_int = ops.poisson.n_interior
        x_int, x_skel = ops.poisson.solve_ordered(rhs[:n_int], rhs[n_int:])
        lo = np.minimum(np.minimum(x_int.min(axis=0), x_skel.min(axis=0)), 0.0)  # vertex 0 is pinned at 0
        hi = np.maximum(np.maximum(x_int.max(axis=0), x_skel.max(axis=0)), 0.0)
        centre = 0.5 * (lo + hi)
        x_int -= centre
        x_skel -= centre
        out[:, vertex[:n_int]] = x_int.reshape(n_int, 3, len(chunk)).transpose(2, 0, 1)
        out[:, vertex[n_int:]] = x_skel.reshape(-1, 3, len(chunk)).transpose(2, 0, 1)
        out[:, 0] = -centre.reshape(3, len(chunk)).T

    starts = range(0, n_batch, size)
    n_threads = max(1, min(len(starts), n_cpu)) if threads is None else int(threads)
    if n_threads < 1:
        raise InvalidInputError(f"threads must be >= 1; got {threads}")
    with single_blas_thread() if sine else contextlib.nullcontext():
        if n_threads == 1:
            for start in starts:
                solve(start)
        else:  # the solves and numpy's array loops release the GIL: chunks solve side by side
            with ThreadPoolExecutor(n_threads) as pool:
                list(pool.map(solve, starts))
    if boxes is not None:
        box_list = [boxes] if isinstance(boxes, Box) else list(boxes)
        if len(box_list) != n_batch:
            raise InvalidInputError(f"boxes must give one box per feature set; got {len(box_list)} boxes "
                                    f"for {n_batch} feature sets")
        pos = np.stack([place_in_box(p, b, fit=fit) for p, b in zip(pos, box_list)])
    return pos[0] if single else pos


def bounds(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper corners of the bounding box of `vertices` (n, 3), column by column.

    ``v.min(axis=0)`` on a C-ordered (n, 3) array runs numpy's inner loop over the 3 entries of a row:
    0.31 ms for 9602 vertices, against 0.02 ms for three reductions of strided columns.
    """
    return (np.array([vertices[:, a].min() for a in range(3)]),
            np.array([vertices[:, a].max() for a in range(3)]))


def _affine(vertices: np.ndarray, scale: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """``vertices * scale + offset`` for (n, 3) vertices, column by column (see :func:`bounds`: 0.05 ms
    instead of 0.4 ms for 9602 vertices)."""
    out = np.empty_like(vertices)
    for a in range(3):
        np.multiply(vertices[:, a], scale[a], out=out[:, a])
        out[:, a] += offset[a]
    return out


def place_in_box(vertices, box: Box, *, fit: str = "center") -> np.ndarray:
    """`vertices` (n, 3) moved (``fit="center"``) or moved and scaled (``fit="scale"``) into `box`."""
    if fit not in ("center", "scale"):
        raise InvalidInputError(f"fit must be 'center' or 'scale'; got {fit!r}")
    v = np.asarray(vertices, dtype=float)
    lo, hi = bounds(v)
    mid = 0.5 * (lo + hi)
    scale = np.ones(3)
    if fit == "scale":
        half = 0.5 * (hi - lo)
        np.divide(box.half_size, half, out=scale, where=half > 0)
    return _affine(v, scale, np.asarray(box.center, dtype=float) - mid * scale)


def map_between_boxes(vertices, source: Box, target: Box) -> np.ndarray:
    """`vertices` (n, 3) under the axis-aligned affine map taking box `source` onto box `target`.

    What a refinement or an edit does to a part's mesh when it changes the part's box: the mesh keeps
    its place relative to its box (a mesh that does not fill its box still does not). Along an axis
    where `source` is flat (half size 0) the mesh is only moved.
    """
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InvalidInputError(f"vertices must have shape (n, 3); got {v.shape}")
    src_half, dst_half = np.asarray(source.half_size, float), np.asarray(target.half_size, float)
    scale = np.divide(dst_half, src_half, out=np.ones(3), where=src_half > 0)
    out = (v - source.center) * scale + target.center
    if not np.isfinite(out).all():
        raise InvalidInputError(f"the map from box {source.half_size.tolist()} onto box {target.half_size.tolist()} "
                                "scales the mesh beyond floating point; one of the boxes is degenerate")
    return out


def carry_mesh(mesh, source: Box, target: Box):
    """A new ``trimesh.Trimesh``: `mesh` under :func:`map_between_boxes` from `source` onto `target`."""
    trimesh = require("trimesh")

    return trimesh.Trimesh(map_between_boxes(mesh.vertices, source, target), np.asarray(mesh.faces), process=False)
