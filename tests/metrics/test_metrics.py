"""Metrics against hand-computed cases, brute force, and loop transcriptions of the public conventions."""

import itertools
import json
import re

import numpy as np
import pytest
import trimesh

from sdm_core.cli.main import main
from sdm_core.exceptions import InvalidInputError
from sdm_core.metrics import (
    JSDRangeWarning,
    chamfer,
    chamfer_set_metrics,
    coverage,
    emd_approx,
    emd_exact,
    evaluate_sets,
    jsd,
    minimum_matching_distance,
    nearest_chamfer,
    normalize,
    occupancy_grid,
    one_nna,
    pairwise_chamfer,
    pairwise_emd,
)


def _brute_chamfer(a, b):
    d = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return d.min(axis=1).mean() + d.min(axis=0).mean()


def test_chamfer_hand_case_and_brute_force():
    a = np.array([[0.0, 0, 0], [1, 0, 0]])
    b = np.array([[0.0, 0, 0], [0, 2, 0], [1, 0, 0]])
    # a -> b: 0, 0; b -> a: 0, min(4, 5) = 4, 0  =>  0 + 4/3
    assert chamfer(a, b) == pytest.approx(4.0 / 3.0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, y = rng.normal(size=(50, 3)), rng.normal(size=(70, 3))
        assert chamfer(x, y) == pytest.approx(_brute_chamfer(x, y), abs=1e-12)


def test_pairwise_chamfer_matches_every_pair():
    rng = np.random.default_rng(1)
    A, B = rng.normal(size=(4, 30, 3)), rng.normal(size=(3, 30, 3))
    D = pairwise_chamfer(A, B)
    assert D.shape == (4, 3)
    for i, j in itertools.product(range(4), range(3)):
        assert D[i, j] == pytest.approx(_brute_chamfer(A[i], B[j]), abs=1e-12)
    S = pairwise_chamfer(A)
    assert np.allclose(S, S.T) and np.allclose(np.diag(S), 0.0)
    assert S[0, 1] == pytest.approx(_brute_chamfer(A[0], A[1]), abs=1e-12)


def _shapes(rng, count, points=300):  # clouds on jittered boxes of varied proportions: near and far pairs
    out = []
    for _ in range(count):
        half = rng.uniform(0.1, 0.5, 3)
        p = rng.uniform(-1, 1, (points, 3))
        axis = rng.integers(0, 3, points)
        p[np.arange(points), axis] = np.sign(p[np.arange(points), axis])  # onto the faces
        out.append(p * half + rng.normal(0, 0.01, (points, 3)))
    return np.stack(out)


@pytest.mark.parametrize("group_sizes", [(16, 4), (8,), (1,), (64, 16, 4, 2)])
def test_nearest_chamfer_is_the_full_matrix_minimum_and_argmin(group_sizes):
    rng = np.random.default_rng(11)
    X = _shapes(rng, 24)
    X[7] = X[3]  # a duplicate: a zero distance and a tie for the others
    X[15] = X[9] + 1e-12
    labels = rng.integers(0, 3, len(X))
    labels[5] = 3  # a group with one cloud: nothing else in it
    full = pairwise_chamfer(X)
    np.fill_diagonal(full, np.inf)
    out = nearest_chamfer(X, labels, group_sizes=group_sizes, candidates=1)
    for k in range(4):
        block = np.where((labels == k)[None], full, np.inf)
        assert np.array_equal(out["min"][:, k], block.min(axis=1))
        expected = np.where(np.isfinite(block.min(axis=1)), block.argmin(axis=1), -1)
        assert np.array_equal(out["argmin"][:, k], expected)
    assert out["argmin"][5, 3] == -1 and out["min"][5, 3] == np.inf
    assert out["pairs_total"] == 24 * 23 // 2 and 0 < out["pairs_exact"] <= out["pairs_total"]
    if group_sizes == (1,):  # groups of one point: the bound is the exact value, nothing else is computed
        assert out["pairs_exact"] < out["pairs_total"]


def test_chamfer_set_metrics_equal_the_matrix_metrics():
    rng = np.random.default_rng(12)
    for n_gen, n_ref in ((9, 14), (14, 9), (1, 5), (5, 1)):
        gen, ref = _shapes(rng, n_gen), _shapes(rng, n_ref)
        if n_gen > 2 and n_ref > 2:
            gen[1] = ref[2]  # a generated cloud equal to a reference: ties across the sets
        rg, rr, gg = pairwise_chamfer(ref, gen), pairwise_chamfer(ref), pairwise_chamfer(gen)
        got = chamfer_set_metrics(gen, ref)
        assert got["mmd_cd"] == minimum_matching_distance(rg.T)
        assert got["cov_cd"] == coverage(rg.T)
        assert got["1nna_cd"] == one_nna(rr, rg, gg)
        total = (n_gen + n_ref) * (n_gen + n_ref - 1) // 2
        assert got["cd_pairs"]["total"] == total
    with pytest.raises(InvalidInputError, match=r"the two sets must be stacked clouds of one size, \(G, n, 3\) "
                                                r"and \(R, n, 3\); got \(2, 300, 3\) and \(2, 10, 3\)"):
        chamfer_set_metrics(_shapes(rng, 2), _shapes(rng, 2, points=10))
    with pytest.raises(InvalidInputError, match=r"groups must be one integer >= 0 per cloud \(2\)"):
        nearest_chamfer(_shapes(rng, 2), [0.5, 1.0])
    with pytest.raises(InvalidInputError, match=r"groups must be one integer >= 0 per cloud \(2\)"):
        nearest_chamfer(_shapes(rng, 2), [0])
    with pytest.raises(InvalidInputError, match=r"group_sizes must be integers >= 1 and candidates >= 1; got "
                                                r"\(0,\) and 3"):
        nearest_chamfer(_shapes(rng, 2), [0, 1], group_sizes=(0,))
    with pytest.raises(InvalidInputError, match=r"workers must be a positive number of threads or -1 \(all "
                                                r"cores\); got 0"):
        nearest_chamfer(_shapes(rng, 2), [0, 1], workers=0)


def test_exact_emd_against_every_permutation():
    rng = np.random.default_rng(2)
    for _ in range(5):
        a, b = rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
        cost = np.linalg.norm(a[:, None] - b[None], axis=-1)
        best = min(cost[np.arange(6), list(p)].mean() for p in itertools.permutations(range(6)))
        assert emd_exact(a, b) == pytest.approx(best, abs=1e-12)
    # a translation by t moves every point by |t|
    a = rng.normal(size=(40, 3))
    assert emd_exact(a, a + [0.3, 0.0, 0.4]) == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(InvalidInputError, match="EMD needs clouds of the same size; got 40 and 3"):
        emd_exact(a, a[:3])


def test_approximate_emd_is_exact_on_small_clouds_and_labelled_approx_in_reports():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    assert emd_approx(a, b, points=100) == emd_exact(a, b)
    assert emd_approx(a, b, points=30, seed=1) == emd_approx(a, b, points=30, seed=1)  # seeded
    M = pairwise_emd(np.stack([a, b]), method="approx", points=30)
    assert M[0, 0] == 0.0 and M[0, 1] == M[1, 0] > 0
    with pytest.raises(InvalidInputError, match="EMD method must be 'exact' or 'approx'"):
        pairwise_emd(np.stack([a, b]), method="sinkhorn")
    report = evaluate_sets([a * 0.1, b * 0.1], [b * 0.1, a * 0.1], emd="approx", points=100, emd_points=30)
    assert report["emd"].startswith("approx")


def test_pairwise_emd_in_processes_matches_one_process_entry_by_entry():
    rng = np.random.default_rng(4)
    A, B = rng.normal(size=(5, 60, 3)), rng.normal(size=(3, 60, 3))
    for b in (None, B):
        serial = pairwise_emd(A, b)
        assert np.array_equal(pairwise_emd(A, b, workers=2), serial)
        assert np.array_equal(pairwise_emd(A, b, workers=-1), serial)
    expected = np.array([[emd_exact(A[i], B[j]) for j in range(3)] for i in range(5)])
    assert np.array_equal(pairwise_emd(A, B, workers=2), expected)
    for bad in (0, -2, 1.5, True):
        with pytest.raises(InvalidInputError, match=r"workers must be a positive number of processes or -1 "
                                                    rf"\(all cores\); got {re.escape(repr(bad))}"):
            pairwise_emd(A, B, workers=bad)


def _loop_mmd_cov(d):  # d[i, j]: generated i, reference j (PointFlow's lgan_mmd_cov, written as loops)
    mmd = np.mean([min(d[i, j] for i in range(d.shape[0])) for j in range(d.shape[1])])
    matched = {min(range(d.shape[1]), key=lambda j: d[i, j]) for i in range(d.shape[0])}
    return mmd, len(matched) / d.shape[1]


def test_mmd_and_coverage_hand_case_and_loops():
    d = np.array([[1.0, 5.0, 9.0],
                  [2.0, 0.5, 7.0]])  # 2 generated, 3 references
    assert minimum_matching_distance(d) == pytest.approx((1.0 + 0.5 + 7.0) / 3)
    assert coverage(d) == pytest.approx(2 / 3)  # generated 0 -> ref 0, generated 1 -> ref 1
    rng = np.random.default_rng(4)
    for _ in range(5):
        m = rng.random((7, 5))
        mmd, cov = _loop_mmd_cov(m)
        assert minimum_matching_distance(m) == pytest.approx(mmd, abs=1e-12) and coverage(m) == pytest.approx(cov)


def _loop_1nna(rr, rg, gg):
    n_r, n_g = len(rr), len(gg)
    dist = np.block([[rr, rg], [rg.T, gg]])
    labels = [1] * n_r + [0] * n_g
    correct = 0
    for i in range(n_r + n_g):
        nearest = min((j for j in range(n_r + n_g) if j != i), key=lambda j: dist[j, i])
        correct += labels[nearest] == labels[i]
    return correct / (n_r + n_g)


def test_one_nna_hand_cases_and_loops():
    # two well separated sets: every nearest neighbour is of the same set -> accuracy 1
    ref = np.array([[0.0, 0, 0], [0.1, 0, 0]])[:, None, :]
    gen = np.array([[5.0, 0, 0], [5.1, 0, 0]])[:, None, :]
    d = lambda x, y: np.linalg.norm(x[:, None, 0] - y[None, :, 0], axis=-1)  # noqa: E731
    assert one_nna(d(ref, ref), d(ref, gen), d(gen, gen)) == 1.0
    # interleaved sets: every nearest neighbour is of the other set -> accuracy 0
    r = np.array([[0.0], [2.0]])
    g = np.array([[1.0], [3.0]])
    dd = lambda x, y: np.abs(x - y.T)  # noqa: E731
    assert one_nna(dd(r, r), dd(r, g), dd(g, g)) == 0.0
    rng = np.random.default_rng(5)
    for _ in range(5):
        pts_r, pts_g = rng.random((6, 2)), rng.random((4, 2))
        f = lambda x, y: np.linalg.norm(x[:, None] - y[None], axis=-1)  # noqa: E731
        assert one_nna(f(pts_r, pts_r), f(pts_r, pts_g), f(pts_g, pts_g)) == pytest.approx(
            _loop_1nna(f(pts_r, pts_r), f(pts_r, pts_g), f(pts_g, pts_g)))


def _loop_occupancy(clouds, resolution):  # latent_3d_points' grid and nearest-grid-point counting, as loops
    spacing = 1.0 / (resolution - 1)
    grid = [(i * spacing - 0.5, j * spacing - 0.5, k * spacing - 0.5) for i in range(resolution)
            for j in range(resolution) for k in range(resolution)]
    grid = np.array([g for g in grid if np.linalg.norm(g) <= 0.5])
    counts = np.zeros(len(grid))
    for cloud in clouds:
        for p in cloud:
            counts[np.argmin(((grid - p) ** 2).sum(axis=1))] += 1
    return counts


def test_jsd_is_symmetric_zero_on_identical_sets_and_matches_the_grid_convention():
    from scipy.stats import entropy

    rng = np.random.default_rng(6)
    a = [normalize(rng.normal(size=(200, 3))) for _ in range(3)]
    b = [normalize(rng.normal(size=(200, 3)) * [1, 0.3, 1]) for _ in range(3)]
    assert jsd(a, a) == pytest.approx(0.0, abs=1e-12)
    assert jsd(a, b) == pytest.approx(jsd(b, a), abs=1e-12) and 0 < jsd(a, b) <= 1
    counts_a, counts_b = _loop_occupancy(a, 8), _loop_occupancy(b, 8)
    assert np.array_equal(occupancy_grid(a, 8), counts_a)
    p, q = counts_a / counts_a.sum(), counts_b / counts_b.sum()
    m = (p + q) / 2
    expected = entropy(m, base=2) - (entropy(p, base=2) + entropy(q, base=2)) / 2
    assert jsd(a, b, resolution=8) == pytest.approx(expected, abs=1e-12)
    # disjoint supports: the maximum, 1 bit
    left, right = [np.array([[-0.3, 0.0, 0.0]])], [np.array([[0.3, 0.0, 0.0]])]
    assert jsd(left, right) == pytest.approx(1.0, abs=1e-12)
    # a point outside the sphere: a warning, and it counts for its nearest grid point (latent_3d_points)
    far = [np.array([[1.0, 0, 0], [0.3, 0, 0]])]
    with pytest.warns(JSDRangeWarning, match=r"50.0% of the points lie outside the sphere of radius 0.5"):
        counts = occupancy_grid(far, 8)
    assert np.array_equal(counts, _loop_occupancy(far, 8))
    with pytest.warns(JSDRangeWarning):
        # P = (1/2, 1/2) over two cells, Q = (1, 0): M = (3/4, 1/4)
        assert jsd(far, right) == pytest.approx(entropy([0.75, 0.25], base=2) - 0.5, abs=1e-12)


def test_normalizations():
    rng = np.random.default_rng(7)
    p = rng.normal(size=(100, 3)) * [3, 1, 2] + 5
    s = normalize(p, "unit-sphere")
    assert np.linalg.norm(s, axis=1).max() == pytest.approx(0.5)
    assert np.allclose((s.min(axis=0) + s.max(axis=0)) / 2, 0)
    box = normalize(p, "unit-bbox")
    assert np.linalg.norm(np.ptp(box, axis=0)) == pytest.approx(1.0)
    assert np.array_equal(normalize(p, "none"), p)
    with pytest.raises(InvalidInputError, match="normalization must be 'unit-sphere', 'unit-bbox' or 'none'"):
        normalize(p, "unit-cube")
    with pytest.raises(InvalidInputError, match="coincident points"):
        normalize(np.zeros((4, 3)))


def test_sdm_evaluate_on_meshes_and_point_clouds(tmp_path, capsys):
    gen, ref = tmp_path / "gen", tmp_path / "ref"
    gen.mkdir()
    ref.mkdir()
    rng = np.random.default_rng(8)
    for k in range(3):
        trimesh.creation.box(extents=[1, 1 + 0.1 * k, 1]).export(gen / f"box_{k}.obj")
        np.save(ref / f"cloud_{k}.npy", rng.normal(size=(300, 3)))
    (gen / "notes.txt").write_text("ignored")
    assert main(["evaluate", str(gen), str(ref), "-o", str(tmp_path / "r.json"), "--points", "256",
                 "--markdown"]) == 0
    report = json.loads((tmp_path / "r.json").read_text())
    for key in ("mmd_cd", "cov_cd", "1nna_cd", "mmd_emd", "cov_emd", "1nna_emd", "jsd"):
        assert isinstance(report[key], float)
    assert report["n_generated"] == 3 and report["n_reference"] == 3 and report["points"] == 256
    assert report["normalization"] == "unit-sphere" and report["emd"] == "exact"
    assert 0 <= report["cov_cd"] <= 1 and 0 <= report["1nna_cd"] <= 1
    assert "| mmd_cd |" in capsys.readouterr().out
    # the same sets with exact metrics computed directly
    from sdm_core.metrics import load_clouds

    _, g = load_clouds(gen, points=256, seed=0)
    _, r = load_clouds(ref, points=256, seed=1000)
    direct = evaluate_sets(g, r, points=256)
    assert direct["mmd_cd"] == pytest.approx(report["mmd_cd"], abs=1e-12)
    assert main(["evaluate", str(gen), str(ref), "-o", str(tmp_path / "n.json"), "--emd", "none",
                 "--normalize", "none"]) == 0
    report = json.loads((tmp_path / "n.json").read_text())
    assert report["mmd_emd"] is None and isinstance(report["jsd"], float) and report["jsd_outside_share"] > 0.5
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["evaluate", str(empty), str(ref), "-o", str(tmp_path / "x.json")]) == 1
    assert "holds no shape" in capsys.readouterr().err
    np.save(ref / "bad.npy", np.zeros((4, 2)))
    assert main(["evaluate", str(gen), str(ref), "-o", str(tmp_path / "x.json")]) == 1
    assert "must hold an (N, 3) array of numbers; got shape (4, 2) of float64" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_matrices_and_set_metrics_in_blocks_on_an_executor_equal_one_process(capsys):
    from concurrent.futures import ThreadPoolExecutor

    from sdm_core.exceptions import SdmError
    from sdm_core.metrics.pointclouds import blocked_matrix
    from tests.executors import Lossy

    rng = np.random.default_rng(3)
    gen = [rng.normal(size=(96, 3)) * [1, 0.5, 0.3] for _ in range(9)]
    ref = [rng.normal(size=(96, 3)) * [1, 0.6, 0.3] for _ in range(7)]
    A, B = np.stack(gen), np.stack(ref)
    with ThreadPoolExecutor(2) as pool:
        for B_ in (None, B):  # blocks that do not divide the sets, both shapes of matrix: the same values
            assert np.array_equal(pairwise_chamfer(A, B_, executor=pool, block=4), pairwise_chamfer(A, B_))
            assert np.array_equal(pairwise_emd(A, B_, executor=pool, block=2), pairwise_emd(A, B_))
        blocked = evaluate_sets(gen, ref, points=96, executor=pool, progress=True)
    direct = evaluate_sets(gen, ref, points=96)
    for key in ("mmd_cd", "cov_cd", "1nna_cd", "mmd_emd", "cov_emd", "1nna_emd", "jsd"):
        assert blocked[key] == direct[key], key
    assert blocked["cd_pairs"] == {"exact": 120, "total": 120}
    err = capsys.readouterr().err  # a bar per matrix as its blocks finish
    assert err.count("chamfer blocks: 100%") == 3 and err.count("emd blocks: 100%") == 3

    with Lossy(10 ** 6, workers=1) as pool, pytest.raises(SdmError, match=r"the chamfer block of rows 0-3 and columns 0-3: its task "
                                                          r"failed twice \(RuntimeError: worker lost\); no metric"):
        pairwise_chamfer(A, executor=pool, block=4)
    with pytest.raises(InvalidInputError, match="`block` must be an integer >= 1; got 0"):
        blocked_matrix("chamfer", A, executor=ThreadPoolExecutor(1), block=0)
    with pytest.raises(InvalidInputError, match="`executor` must be a concurrent.futures.Executor or a dask Client"):
        pairwise_emd(A, executor="tcp://host:1")


def test_sdm_evaluate_on_an_existing_dask_scheduler(tmp_path, capsys):
    from tests.deps import need

    distributed = need("distributed")
    gen, ref = tmp_path / "gen", tmp_path / "ref"
    gen.mkdir()
    ref.mkdir()
    rng = np.random.default_rng(8)
    for k in range(5):
        np.save(gen / f"g_{k}.npy", rng.normal(size=(128, 3)))
        np.save(ref / f"r_{k}.npy", rng.normal(size=(128, 3)) * [1, 0.5, 1])
    assert main(["evaluate", str(gen), str(ref), "-o", str(tmp_path / "one.json"), "--points", "128"]) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert main(["evaluate", str(gen), str(ref), "-o", str(tmp_path / "dask.json"), "--points", "128",
                     "--scheduler", cluster.scheduler_address]) == 0
    one, dask = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("one", "dask"))
    assert dask["scheduler"] == cluster.scheduler_address
    for key in ("mmd_cd", "cov_cd", "1nna_cd", "mmd_emd", "cov_emd", "1nna_emd", "jsd"):
        assert dask[key] == one[key], key
    capsys.readouterr()
    assert main(["evaluate", str(gen), str(ref), "-o", str(tmp_path / "x.json"), "--scheduler", "tcp://x:1",
                 "--workers", "2"]) == 1
    assert "--scheduler and --workers exclude each other" in capsys.readouterr().err
