"""Reconstruction from features: exact round trips, batching, placement in boxes."""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh

from sdm_core.exceptions import InvalidInputError
from sdm_core.geometry.features import extract_features
from sdm_core.geometry.reconstruction import bounds, place_in_box, reconstruct
from sdm_core.geometry.registration import register_part
from sdm_core.geometry.template import get_template
from sdm_core.structures import Box
from tests.geometry.test_registration import bent_slab, turned_leg


def _centred(v):
    return v - 0.5 * (v.min(axis=0) + v.max(axis=0))


def _size(v):
    return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))


@pytest.mark.parametrize("res", ["4.8k", "19.2k"])
def test_round_trip_of_a_strong_deformation(res):
    t = get_template(res)
    x, y, z = t.vertices.T
    ang = 3.0 * y
    q = np.stack([x * np.cos(ang) - z * np.sin(ang), 3 * y + 0.2 * x ** 2, x * np.sin(ang) + z * np.cos(ang)], 1)
    out = reconstruct(extract_features(q, template=t), template=t)
    assert np.abs(out - _centred(q)).max() < 1e-6 * _size(q)


def test_round_trip_of_registered_parts():
    """register -> features -> reconstruct reproduces the registered meshes (batched) to 1e-6."""
    t = get_template("4.8k")
    parts = [turned_leg(), bent_slab(), trimesh.creation.torus(0.3, 0.08)]
    regs = np.stack([register_part(m, resolution=t).vertices for m in parts])
    out = reconstruct(extract_features(regs, template=t), template=t)
    for registered, rebuilt in zip(regs, out):
        assert np.abs(rebuilt - _centred(registered)).max() < 1e-6 * _size(registered)


def test_batch_equals_one_at_a_time():
    t = get_template("4.8k")
    rng = np.random.default_rng(1)
    feats = np.tile([0, 0, 0, 1, 0, 0, 1, 0, 1.0], (11, t.n_vertices, 1)) + 0.05 * rng.normal(size=(11, t.n_vertices, 9))
    batch = reconstruct(feats, template=t)
    assert batch.shape == (11, t.n_vertices, 3)
    for k in (0, 7, 10):  # across the internal chunks
        assert np.allclose(batch[k], reconstruct(feats[k], template=t), atol=1e-12)


def test_placement_in_boxes():
    t = get_template("4.8k")
    f = extract_features(t.vertices * [2.0, 1.0, 0.5], template=t)
    box = Box([1.0, 2.0, 3.0], [0.5, 0.5, 0.5])
    centred = reconstruct(f, template=t, boxes=[box])
    assert np.allclose(centred.min(axis=0), [0.0, 1.5, 2.75]) and np.allclose(centred.max(axis=0), [2.0, 2.5, 3.25])
    scaled = reconstruct(f, template=t, boxes=box, fit="scale")
    assert np.allclose(scaled.min(axis=0), box.lower) and np.allclose(scaled.max(axis=0), box.upper)


def test_bounds_and_placement_equal_the_row_wise_formulas():
    """bounds and place_in_box work column by column; the numbers are numpy's row-wise ones, also for a
    flat axis (kept, only moved) and for a strided view."""
    rng = np.random.default_rng(5)
    v = rng.normal(size=(500, 3)) * [1.0, 0.0, 3.0] + [0.5, 2.0, -1.0]
    for arr in (v, np.asfortranarray(v), np.repeat(v, 2, axis=0)[::2]):
        lo, hi = bounds(arr)
        assert np.array_equal(lo, arr.min(axis=0)) and np.array_equal(hi, arr.max(axis=0))
        box = Box([1.0, -2.0, 0.25], [0.5, 0.1, 2.0])
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        scale = np.where(half > 0, box.half_size / np.where(half > 0, half, 1.0), 1.0)
        assert np.allclose(place_in_box(arr, box, fit="scale"), (arr - mid) * scale + box.center, rtol=0, atol=1e-13)
        assert np.allclose(place_in_box(arr, box), arr - mid + box.center, rtol=0, atol=1e-13)


def test_bad_inputs():
    t = get_template("4.8k")
    f = np.tile([0, 0, 0, 1, 0, 0, 1, 0, 1.0], (t.n_vertices, 1))
    with pytest.raises(InvalidInputError, match=r"features must have shape \(2402, 9\) or \(B, 2402, 9\)"):
        reconstruct(f[:100], template=t)
    with pytest.raises(InvalidInputError, match="boxes must give one box per feature set; got 2 boxes for 1"):
        reconstruct(f, template=t, boxes=[Box([0, 0, 0], [1, 1, 1])] * 2)
    with pytest.raises(InvalidInputError, match="fit must be 'center' or 'scale'; got 'stretch'"):
        place_in_box(t.vertices, Box([0, 0, 0], [1, 1, 1]), fit="stretch")


@pytest.mark.parametrize("solver", ["sine", "superlu"])
def test_chunks_solved_in_threads_equal_one_thread(solver, monkeypatch):
    monkeypatch.setattr("sdm_core.geometry.reconstruction._CHUNK_SINE", 8)  # several chunks for both solvers
    monkeypatch.setattr("sdm_core.geometry.reconstruction._CHUNK_SINE_MIN", 8)
    tpl = get_template("4.8k")
    rng = np.random.default_rng(3)
    stretched = np.stack([tpl.vertices * rng.uniform(0.2, 2.0, 3) + 0.01 * rng.normal(size=tpl.vertices.shape)
                          for _ in range(19)])  # three chunks of parts, the last one short
    feats = extract_features(stretched, template=tpl)
    one = reconstruct(feats, template=tpl, threads=1, solver=solver)
    assert np.array_equal(reconstruct(feats, template=tpl, threads=2, solver=solver), one)
    assert np.allclose(one[4] - one[4].mean(axis=0), stretched[4] - stretched[4].mean(axis=0), atol=1e-3)
    with pytest.raises(InvalidInputError, match="threads must be >= 1; got 0"):
        reconstruct(feats, template=tpl, threads=0, solver=solver)


@pytest.mark.parametrize("res", ["4.8k", "19.2k"])
def test_the_two_solvers_agree_to_rounding(res):
    """The sine-transform solver (the default on the built-in templates) against SuperLU's factor, on a
    batch of strongly deformed parts that spans two of its chunks."""
    t = get_template(res)
    x, y, z = t.vertices.T
    rng = np.random.default_rng(4)
    shapes = []
    for _ in range(70 if res == "4.8k" else 3):
        ang = rng.uniform(-3.0, 3.0) * y
        shapes.append(np.stack([x * np.cos(ang) - z * np.sin(ang), rng.uniform(0.5, 3.0) * y + 0.2 * x ** 2,
                                x * np.sin(ang) + z * np.cos(ang)], 1))
    feats = extract_features(np.stack(shapes), template=t)
    sine = reconstruct(feats, template=t, solver="sine")
    assert np.array_equal(reconstruct(feats, template=t), sine)  # auto
    lu = reconstruct(feats, template=t, solver="superlu")
    assert np.abs(sine - lu).max() < 1e-10 * _size(lu[0])
    assert np.abs(sine[-1] - _centred(shapes[-1])).max() < 1e-6 * _size(shapes[-1])


def test_a_template_without_the_grid_stencil_is_solved_by_superlu():
    """A template whose Laplacian is not the cube grid's (here: weights moved by 1 %) has no sine solver:
    "auto" takes SuperLU, "sine" is refused by name."""
    tpl = get_template("4.8k")
    i, j = tpl.edges.T
    w = tpl.cot_weights * (1.0 + 0.01 * np.cos(np.arange(len(i))))
    n = tpl.n_vertices
    adj = sp.csr_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(n, n))
    other = dataclasses.replace(tpl, laplacian=(sp.diags(np.asarray(adj.sum(axis=1)).ravel()) - adj).tocsr())
    feats = extract_features(tpl.vertices * [2.0, 1.0, 0.5], template=tpl)
    assert np.array_equal(reconstruct(feats, template=other), reconstruct(feats, template=other, solver="superlu"))
    with pytest.raises(InvalidInputError, match="solver='sine' needs a template whose cube faces carry the grid's "
                                                "5-point stencil; the 4.8k template does not"):
        reconstruct(feats, template=other, solver="sine")
    with pytest.raises(InvalidInputError, match="solver must be one of 'auto', 'sine', 'superlu'; got 'cg'"):
        reconstruct(feats, template=tpl, solver="cg")


@pytest.mark.parametrize("chunk", [32, 2])
def test_a_channel_major_view_is_read_in_place_with_the_same_result(chunk, monkeypatch):
    """The networks hand over (B, V, 9) features as a view of a (9, V, B) array, which is read block by block
    without a copy, also when the batch is split into chunks (each a strided slice of it)."""
    monkeypatch.setattr("sdm_core.geometry.reconstruction._CHUNK_SINE", chunk)
    monkeypatch.setattr("sdm_core.geometry.reconstruction._CHUNK_SINE_MIN", chunk)
    monkeypatch.setattr("sdm_core.geometry.reconstruction._CHUNK", chunk)
    tpl = get_template("4.8k")
    rng = np.random.default_rng(6)
    feats = extract_features(np.stack([tpl.vertices * rng.uniform(0.5, 2.0, 3) for _ in range(5)]), template=tpl)
    view = np.ascontiguousarray(feats.transpose(2, 1, 0)).transpose(2, 1, 0)
    assert not view.flags.c_contiguous and np.array_equal(view, feats)
    copies = []
    real = np.ascontiguousarray
    monkeypatch.setattr("sdm_core.geometry.features.np.ascontiguousarray", lambda a, **kw: (copies.append(a.shape), real(a, **kw))[1])
    for solver in ("sine", "superlu"):
        from_view = reconstruct(view, template=tpl, solver=solver)
        assert not copies  # no block of the view was copied
        assert np.allclose(from_view, reconstruct(feats, template=tpl, solver=solver), rtol=0, atol=1e-13)
        assert copies  # the C-ordered (B, V, 9) features are copied per block
        copies.clear()


def test_float32_features_are_converted_block_by_block_with_the_result_of_float64(monkeypatch):
    """A network's float32 output is reconstructed as its float64 conversion is, without a float64 copy of
    the whole batch (the channel-major view's blocks are converted one at a time)."""
    tpl = get_template("4.8k")
    rng = np.random.default_rng(8)
    feats = extract_features(np.stack([tpl.vertices * rng.uniform(0.5, 2.0, 3) for _ in range(3)]), template=tpl)
    single = np.ascontiguousarray(feats.transpose(2, 1, 0), dtype=np.float32).transpose(2, 1, 0)
    converted = []
    real = np.ascontiguousarray
    monkeypatch.setattr("sdm_core.geometry.features._RS_BLOCK", 2048)  # blocks of 682 of the 2402 vertices
    monkeypatch.setattr("sdm_core.geometry.features.np.ascontiguousarray",
                        lambda a, **kw: (converted.append((a.shape, a.dtype)), real(a, **kw))[1])
    for solver in ("sine", "superlu"):
        got = reconstruct(single, template=tpl, solver=solver)
        assert got.dtype == np.float64
        # block by block: (9, step, B) float32 blocks, never the whole batch at once
        assert converted and all(shape[0] == 9 and shape[1] < tpl.n_vertices and dtype == np.float32
                                 for shape, dtype in converted)
        converted.clear()
        assert np.allclose(got, reconstruct(single.astype(np.float64), template=tpl, solver=solver), rtol=0, atol=1e-13)
    with pytest.raises(InvalidInputError, match="features contains NaN or inf"):
        bad = single.copy()
        bad[0, 5, 3] = np.nan
        reconstruct(bad, template=tpl)


def test_an_empty_batch_gives_an_empty_result():
    tpl = get_template("4.8k")
    for solver in ("sine", "superlu"):
        out = reconstruct(np.zeros((0, tpl.n_vertices, 9)), template=tpl, solver=solver)
        assert out.shape == (0, tpl.n_vertices, 3)


def test_the_sine_solves_run_on_one_blas_thread_and_the_setting_comes_back(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    from sdm_core.geometry._poisson import FacePoisson

    def blas_threads():
        return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    seen = []
    solve = FacePoisson.solve_ordered
    monkeypatch.setattr(FacePoisson, "solve_ordered", lambda self, *a: (seen.append(blas_threads()), solve(self, *a))[1])
    tpl = get_template("4.8k")
    feats = extract_features(np.stack([tpl.vertices * [2.0, 1.0, 0.5]] * 3), template=tpl)
    with threadpool_limits(2, user_api="blas"):
        before = blas_threads()
        reconstruct(feats, template=tpl)
        assert blas_threads() == before
    assert seen and all(set(s.values()) == {1} for s in seen)
