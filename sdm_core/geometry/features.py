"""Deformation features of a registered template (the PartVAE's input, the paper's ``V x 9`` matrix).

For every template vertex ``i`` the deformation gradient ``T_i`` maps the template's one-ring edges onto
the registered mesh's, fitted by cotangent-weighted least squares (Gao et al. 2018/2019, "ACAP"). ``T_i``
is split by the polar decomposition ``T_i = R_i S_i`` into a rotation and a symmetric stretch; the nine
features are the rotation vector of ``R_i`` (axis times angle, 3 numbers) and the upper triangle of
``S_i`` (``S_xx, S_xy, S_xz, S_yy, S_yz, S_zz``).

Two choices make the features exact and well defined where the plain per-vertex fit is not:

* **Exact reconstruction.** The per-vertex fits are corrected by the smallest change (in the fit's own
  least-squares norm) for which the Laplacian reconstruction of :mod:`sdm_core.geometry.reconstruction`
  reproduces the mesh exactly: an equality-constrained least-squares problem whose matrix depends only on
  the template (its Schur complement is factored once). Without it the round trip would be off by the fit
  residuals (about 1e-3 of the part size on curved parts).
* **Planar one-rings.** A vertex inside a face of the cube has a flat one-ring, so how ``T_i`` acts along
  the face normal is not observed (and never used by the reconstruction). It is set to the direction
  normal to the deformed tangent plane (``T e_u x T e_v``) times a stretch interpolated harmonically across
  the face from the cube's edges, where it is observed. For the template moved by any rotation and
  axis-aligned scaling every ``T_i`` is exact.

Rotation vectors are made consistent across the mesh (no ``2 pi`` jumps or axis sign flips between
neighbours): visiting the vertices breadth-first from vertex 0, each takes the representative
``(theta + 2 pi k) n`` closest to its parent's. Angles can therefore exceed ``pi`` on strongly twisted parts.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..exceptions import InvalidInputError
from . import _mat3
from ._operators import TemplateOperators, template_operators
from .template import Template, get_template

__all__ = ["N_FEATURES", "deformation_gradients", "extract_features", "features_to_gradients",
           "polar_decompose"]

#: features per vertex: rotation vector (3) + upper triangle of the stretch (6)
N_FEATURES = 9
_UPPER = (np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2]))


def _batch(vertices, template: Template, name: str) -> tuple[np.ndarray, bool]:
    arr = np.asarray(vertices, dtype=float)
    single = arr.ndim == 2
    if single:
        arr = arr[None]
    v = template.n_vertices
    if arr.ndim != 3 or arr.shape[1:] != (v, 3):
        raise InvalidInputError(f"{name} must have shape ({v}, 3) or (B, {v}, 3) for the {template.name} "
                                f"template; got {np.shape(vertices)}")
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr, single


def deformation_gradients(vertices, *, template="19.2k") -> np.ndarray:
    """Per-vertex deformation gradients from the template to `vertices`.

    Parameters
    ----------
    vertices : (V, 3) or (B, V, 3) float
        Deformed positions of the template's vertices (any placement; translation does not matter).
    template : Template or resolution, default "19.2k"

    Returns
    -------
    (V, 3, 3) or (B, V, 3, 3) float
        ``T[v] @ (p_v - p_j)`` approximates the deformed edge for every neighbour ``j`` of ``v``.

    Notes
    -----
    Cost per batch: two sparse products, one solve with the Schur complement factored for the template
    (``3B`` right-hand sides) and a few vector operations of length ``B V``; the factorization itself is
    cached per template.
    """
    tpl = template if isinstance(template, Template) else get_template(template)
    pos, single = _batch(vertices, tpl, "vertices")
    grads = np.moveaxis(_gradients(pos, template_operators(tpl)), (0, 1), (2, 3))  # (B, V, 3, 3)
    return grads[0] if single else grads


def _gradients(pos: np.ndarray, ops: TemplateOperators) -> np.ndarray:
    """(3, 3, B, V) deformation gradients (structure-of-arrays)."""
    n_batch, v_count = pos.shape[:2]
    cols = pos.transpose(1, 0, 2).reshape(v_count, 3 * n_batch)  # column b*3 + r
    g = ops.grad_rhs @ cols
    y = np.einsum("vij,vjc->vic", ops.h_inv, g.reshape(v_count, 3, -1)).reshape(3 * v_count, -1)
    lam = ops.schur.solve(np.ascontiguousarray(ops.constraint @ y - ops.laplacian_rows @ cols))
    corr = (ops.constraint.T @ lam).reshape(v_count, 3, -1)
    x = y - np.einsum("vij,vjc->vic", ops.h_inv, corr).reshape(3 * v_count, -1)
    # x[3v + s, b*3 + r] = T_b[v][r, s]
    grads = np.ascontiguousarray(x.reshape(v_count, 3, n_batch, 3).transpose(3, 1, 2, 0))
    _fill_planar_normals(grads, ops)
    return grads


def _fill_planar_normals(grads: np.ndarray, ops: TemplateOperators) -> None:
    """Set ``T e_n`` at face-interior vertices: deformed tangent-plane normal times a harmonic stretch."""
    for (interior, boundary, factor, coupling), axis in zip(ops.face_fill, [0, 0, 1, 1, 2, 2]):
        b, c = (axis + 1) % 3, (axis + 2) % 3
        stretch_b = np.linalg.norm(grads[:, axis][:, :, boundary], axis=0)  # (B, nb)
        stretch_i = factor.solve(np.ascontiguousarray(coupling @ stretch_b.T)).T  # (B, ni)
        normal = _mat3.cross(grads[:, b][:, :, interior], grads[:, c][:, :, interior])  # (3, B, ni)
        length = np.linalg.norm(normal, axis=0)
        grads[:, axis, :, interior] = np.moveaxis(normal * (stretch_i / np.where(length > 0, length, 1.0)), 2, 0)


def polar_decompose(gradients) -> tuple[np.ndarray, np.ndarray]:
    """``T = R S`` with ``R`` a proper rotation and ``S`` symmetric, for (..., 3, 3) arrays.

    When ``det T <= 0`` (a locally flipped mesh) ``S`` gets a non-positive eigenvalue so that ``R`` stays
    a rotation and ``R S`` is still exactly ``T``.

    >>> r, s = polar_decompose(np.diag([2.0, 1.0, 0.5]))
    >>> bool(np.allclose(r, np.eye(3))), bool(np.allclose(s, np.diag([2.0, 1.0, 0.5])))
    (True, True)
    """
    t = np.asarray(gradients, dtype=float)
    if t.shape[-2:] != (3, 3):
        raise InvalidInputError(f"gradients must have shape (..., 3, 3); got {t.shape}")
    lead = t.shape[:-2]
    soa = np.ascontiguousarray(np.moveaxis(t.reshape(-1, 3, 3), 0, 2))
    r, s = _mat3.polar(soa)
    return (np.moveaxis(r, 2, 0).reshape(*lead, 3, 3), np.moveaxis(s, 2, 0).reshape(*lead, 3, 3))


def extract_features(vertices, *, template="19.2k") -> np.ndarray:
    """The nine deformation features of every template vertex.

    Parameters
    ----------
    vertices : (V, 3) or (B, V, 3) float
        Registered meshes (the template's connectivity), e.g. ``register_part(...).vertices``.
    template : Template or resolution, default "19.2k"

    Returns
    -------
    (V, 9) or (B, V, 9) float
        Columns: rotation vector ``(wx, wy, wz)`` (radians), then ``S_xx, S_xy, S_xz, S_yy, S_yz, S_zz``.

    Examples
    --------
    The undeformed unit cube has zero rotation and unit stretch everywhere:

    >>> tpl = get_template("4.8k")
    >>> f = extract_features(tpl.vertices, template=tpl)
    >>> f.shape, bool(np.allclose(f, [0, 0, 0, 1, 0, 0, 1, 0, 1]))
    ((2402, 9), True)
    """
    tpl = template if isinstance(template, Template) else get_template(template)
    ops = template_operators(tpl)
    pos, single = _batch(vertices, tpl, "vertices")
    n_batch, v_count = pos.shape[:2]
    grads = _gradients(pos, ops).reshape(3, 3, -1)
    rot, stretch = _mat3.polar(grads)
    omega = Rotation.from_matrix(np.moveaxis(rot, 2, 0)).as_rotvec().reshape(n_batch, v_count, 3)
    omega = _consistent(omega, ops)
    feats = np.empty((n_batch, v_count, N_FEATURES))
    feats[..., :3] = omega
    feats[..., 3:] = np.moveaxis(stretch[_UPPER[0], _UPPER[1]], 0, 1).reshape(n_batch, v_count, 6)
    return feats[0] if single else feats


def _consistent(omega: np.ndarray, ops: TemplateOperators) -> np.ndarray:
    """Pick per vertex the representative ``(theta + 2 pi k) n`` nearest to its BFS parent's vector."""
    omega = omega.copy()
    theta = np.linalg.norm(omega, axis=-1)
    axis = omega / np.where(theta > 1e-12, theta, 1.0)[..., None]
    for members, parents in ops.bfs_levels:
        ref = omega[:, parents]  # (B, m, 3), already final
        n = axis[:, members]
        th = theta[:, members]
        tiny = th <= 1e-12
        if tiny.any():  # identity: align the axis with the parent's so that k can follow it
            ref_len = np.linalg.norm(ref, axis=-1, keepdims=True)
            n = np.where(tiny[..., None], ref / np.where(ref_len > 0, ref_len, 1.0), n)
        k = np.rint((np.einsum("bmi,bmi->bm", n, ref) - th) / (2 * np.pi))
        omega[:, members] = (th + 2 * np.pi * k)[..., None] * n
    return omega


def features_to_gradients(features) -> np.ndarray:
    """Deformation gradients ``R S`` (..., V, 3, 3) from (..., V, 9) features (inverse of the feature map)."""
    f = check_features(features)
    return np.moveaxis(_gradients_soa(f), (0, 1), (-2, -1))


def feature_array(features) -> np.ndarray:
    """`features` as a float array without a copy where it is one: float32 (a network's output) is kept as
    it is, anything else becomes float64."""
    f = np.asarray(features)
    return f if f.dtype == np.float32 else np.asarray(f, dtype=float)


def check_features(features) -> np.ndarray:
    """:func:`feature_array` of `features`, checked for its shape and for NaN and inf."""
    f = feature_array(features)
    if f.ndim < 2 or f.shape[-1] != N_FEATURES:
        raise InvalidInputError(f"features must have shape (V, 9) or (B, V, 9); got {np.shape(features)}")
    if not np.isfinite(f).all():
        raise InvalidInputError("features contains NaN or inf")
    return f


def _gradients_soa(f: np.ndarray) -> np.ndarray:
    """(3, 3, *lead) gradients from (*lead, 9) features, :data:`_RS_BLOCK` entries at a time."""
    lead = f.shape[:-1]
    comp = np.ascontiguousarray(f.reshape(-1, N_FEATURES).T, dtype=np.float64)  # float32 features too
    n = comp.shape[1]
    out = np.empty((3, 3, n))
    work = _RodriguesWork(min(n, _RS_BLOCK))
    for start in range(0, n, _RS_BLOCK):
        block = out[:, :, start:start + _RS_BLOCK]
        _rs_product(comp[:, start:start + _RS_BLOCK], block, lambda r, s, block=block: block[r, s], work)
    return out.reshape(3, 3, *lead)


def gradient_columns(f: np.ndarray) -> np.ndarray:
    """(3V, 3B) array whose row ``3v + s``, column ``r B + b`` is ``T_b[v][r, s]``, from (B, V, 9) features.

    Columns are grouped by coordinate ``r`` so that, for each entry of ``T``, the parts of the batch are
    contiguous; vertices go in blocks of about :data:`_RS_BLOCK` entries.
    """
    n_batch, v_count = f.shape[:2]
    out = np.empty((v_count, 3, 3, n_batch))  # [v, s, r, b]
    step = max(1, _RS_BLOCK // n_batch)
    channel_major = f.transpose(2, 1, 0)  # (9, V, B): a view
    # f views a channel-major float64 array (or a slice): its blocks are read in place; otherwise each block is
    # copied (and float32 converted) in cache
    in_place = channel_major.strides[-1] == channel_major.itemsize and f.dtype == np.float64
    work = _RodriguesWork(min(v_count, step) * n_batch)
    for v0 in range(0, v_count, step):
        # (9, step, B) per block: transposing all of f at once (41 MB at 60 parts) runs at a fifth of the speed
        comp = channel_major[:, v0:v0 + step]
        if not in_place:
            comp = np.ascontiguousarray(comp, dtype=np.float64)
        block = out[v0:v0 + step]
        _rs_product(comp, block, lambda r, s, block=block: block[:, s, r], work)
    return out.reshape(3 * v_count, 3 * n_batch)


#: entries per block of Rodrigues' formula. Its 26 buffers of this size (6.8 MB) stay in the last-level cache, and
#: each numpy call is long enough that two threads do not wait on each other's interpreter lock: at 32 parts of
#: 19.2K, 0.36 ms per part on one thread and 0.25 on two, against 0.49 and 0.84 for the same code in blocks of 4096
_RS_BLOCK = 32768


class _RodriguesWork:
    """Buffers for :func:`_rs_product`, reused from block to block: a fresh temporary of every step would be
    a fresh allocation (the large ones straight from the kernel, paying a page fault per 4 KiB)."""

    def __init__(self, size: int):
        self.buffers = np.empty((26, max(size, 1)))

    def views(self, shape: tuple) -> list:
        n = int(np.prod(shape))
        return [b.reshape(shape) for b in self.buffers[:, :n]]


def _rs_product(comp, out, where, work: _RodriguesWork) -> None:
    """Write ``R(w) S`` entry by entry into ``where(r, s)`` (an array of ``comp``'s shape without the first
    axis) from features ``comp`` (9, ...), with Rodrigues' formula ``R = I + a [w]x + b [w]x^2``.

    ``a = sin t / t`` and ``b = (1 - cos t) / t^2`` come from ``u = tan(t / 2)``: ``sin t = 2u / (1 + u^2)``
    and ``1 - cos t = 2u^2 / (1 + u^2)``, exact identities without cancellation near ``t = 0`` (so no
    series branch) and finite at ``t = pi`` (``tan`` of a double is never infinite). numpy's ``tan`` is
    vectorized on this machine's CPUs and its ``sin`` and ``cos`` are not: one ``tan`` costs 1.5 ns per
    entry, ``sin`` and ``cos`` 28 together. Where ``w`` is 0 ``t`` is raised to 1e-150: ``a`` and ``b`` then
    only multiply zeros.
    """
    shape = comp.shape[1:]
    wx, wy, wz = comp[0], comp[1], comp[2]
    (t, u, a, b, tmp, bx, by, bz, ax, ay, az, pxx, pyy, pzz, pxy, pxz, pyz, *rot) = work.views(shape)
    np.multiply(wx, wx, out=t)
    np.multiply(wy, wy, out=tmp)
    t += tmp
    np.multiply(wz, wz, out=tmp)
    t += tmp
    np.sqrt(t, out=t)
    np.maximum(t, 1e-150, out=t)
    np.multiply(t, 0.5, out=u)
    np.tan(u, out=u)
    np.multiply(u, u, out=tmp)
    tmp += 1.0
    np.divide(u, tmp, out=a)
    a *= 2.0
    a /= t  # sin t / t
    np.multiply(a, u, out=b)
    b /= t  # (1 - cos t) / t^2
    for coef, dst in ((b, (bx, by, bz)), (a, (ax, ay, az))):
        for w, d in zip((wx, wy, wz), dst):
            np.multiply(coef, w, out=d)
    for x, y, d in ((bx, wx, pxx), (by, wy, pyy), (bz, wz, pzz), (bx, wy, pxy), (bx, wz, pxz), (by, wz, pyz)):
        np.multiply(x, y, out=d)
    # R = I + a [w]x + b (w w^T - t^2 I): the off-diagonal b w_i w_j +- a w_k, the diagonal 1 - b (w_j^2 + w_k^2)
    for d, (x, y) in zip(rot[0:9:4], ((pyy, pzz), (pxx, pzz), (pxx, pyy))):
        np.add(x, y, out=d)
        np.subtract(1.0, d, out=d)
    for d, x, y, op in ((rot[1], pxy, az, np.subtract), (rot[2], pxz, ay, np.add), (rot[3], pxy, az, np.add),
                        (rot[5], pyz, ax, np.subtract), (rot[6], pxz, ay, np.subtract), (rot[7], pyz, ax, np.add)):
        op(x, y, out=d)
    stretch = (comp[3], comp[4], comp[5], comp[4], comp[6], comp[7], comp[5], comp[7], comp[8])  # S row-major
    for r in range(3):
        for s in range(3):
            np.multiply(rot[3 * r], stretch[s], out=u)
            np.multiply(rot[3 * r + 1], stretch[3 + s], out=tmp)
            u += tmp
            np.multiply(rot[3 * r + 2], stretch[6 + s], out=tmp)
            np.add(u, tmp, out=where(r, s))
