"""The preparation pipeline: format, determinism, resume, failures, executors, the dataset API."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import trimesh

from sdm_core.cli.main import main
from sdm_core.datasets.dataset import load
from sdm_core.datasets.preparation import (
    PrepareConfig,
    ShapeSource,
    folder_sources,
    prepare,
    prepare_shape,
    procedural_sources,
)
from sdm_core.exceptions import InvalidInputError
from tests.deps import need

# small and fast: the coarse template, few registration iterations
QUICK_REGISTRATION = dict(stiffness=(10.0, 1.0), fine_stiffness=(), iterations=2, samples=3000, quality_points=500)
FAST = dict(resolution="4.8k")


def fast(**kw):
    from sdm_core.geometry import RegistrationConfig

    return PrepareConfig(**{**FAST, "registration": RegistrationConfig(**QUICK_REGISTRATION), **kw})


def box(center, extents):
    return trimesh.creation.box(extents=extents).apply_translation(center)


def user_table(folder, *, top_label="top"):
    folder.mkdir(parents=True)
    box([0, 0.72, 0], [1.0, 0.04, 0.7]).export(folder / f"{top_label}.obj")
    for name, x, z in (("leg_front_left", -0.45, 0.3), ("leg_front_right", 0.45, 0.3),
                       ("leg_back_left", -0.45, -0.3), ("leg_back_right", 0.45, -0.3)):
        box([x, 0.35, z], [0.05, 0.70, 0.05]).export(folder / f"{name}.obj")
    return folder


def test_procedural_dataset_format_and_load(tmp_path):
    out = tmp_path / "mugs"
    report = prepare(procedural_sources("mug", 4, seed=0), out, config=fast(), progress=False, preview=True)
    assert report.n_ok == 4 and not report.failed and len(report.done) == 4
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format"] == "sdm-dataset" and manifest["category"] == "mug"
    assert [s["status"] for s in manifest["shapes"]] == ["ok"] * 4
    assert len(manifest["split"]["test"]) == 1 and len(manifest["split"]["train"]) == 3
    record = json.loads((out / "shapes" / "mug_00000.json").read_text())
    lo = np.array(record["layout"]["parts"][0]["center"]) - record["layout"]["parts"][0]["half_size"]
    assert record["truth"]["support"][0]["supporter"] == "ground" and lo[1] == pytest.approx(0.0, abs=1e-9)
    with np.load(out / "shapes" / "mug_00000.npz") as data:
        assert data["features"].shape == (len(record["parts"]), 2402, 9) and data["features"].dtype == np.float32
        assert "structure" not in data.files  # slot-dependent arrays are the dataset's (structure.npz)
    with np.load(out / "structure.npz") as data:
        assert data["mug_00000.structure"].shape == (2, 2 * 2 + 9)
        assert data["mug_00000.slots"].tolist() == [0, 1][: len(record["parts"])]
    assert manifest["slots_policy"] == "widen" and manifest["slots_widened"] == {}
    assert manifest["category_spec"]["name"] == "mug" and manifest["category_spec"]["labels"] == ["body", "handle"]
    # canonical frame: unit diagonal, floor at 0, centred on x = z = 0
    boxes = np.array([np.r_[p["center"], p["half_size"]] for p in record["layout"]["parts"]])
    lower, upper = (boxes[:, :3] - boxes[:, 3:]).min(0), (boxes[:, :3] + boxes[:, 3:]).max(0)
    assert np.linalg.norm(upper - lower) == pytest.approx(1.0) and lower[1] == pytest.approx(0.0)
    assert (lower + upper)[[0, 2]] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert (out / "preview.png").read_bytes()[:4] == b"\x89PNG"
    ds = load(out)
    assert len(ds.train) == 3 and len(ds.test) == 1 and ds.slots == ["body", "handle"]
    body = ds.train.features["body"]
    assert body.shape == (3, 2402, 9) and body.min() >= -0.95 - 1e-6 and body.max() <= 0.95 + 1e-6
    assert np.isclose(body.min(), -0.95) and np.isclose(body.max(), 0.95)
    with np.load(out / "shapes" / f"{ds.train.ids[0]}.npz") as data:
        raw = data["features"][0]
    assert np.allclose(ds.denormalize("body", body[0]), raw, atol=1e-5)
    assert ds.train.exists[:, 0].all()
    tensors = ds.train.as_torch()
    assert tuple(tensors["features"]["body"].shape) == (3, 2402, 9)


def test_deterministic_under_a_seed(tmp_path):
    a = prepare(procedural_sources("guitar", 2, seed=3), tmp_path / "a", config=fast(), progress=False)
    b = prepare(procedural_sources("guitar", 2, seed=3), tmp_path / "b", config=fast(), progress=False)
    assert a.n_ok == b.n_ok == 2
    for sid in a.done:
        with np.load(tmp_path / "a" / "shapes" / f"{sid}.npz") as x, np.load(tmp_path / "b" / "shapes" / f"{sid}.npz") as y:
            assert all(np.array_equal(x[k], y[k]) for k in x.files)


def test_resume_after_an_interruption(tmp_path):
    out = tmp_path / "ds"
    sources = procedural_sources("monitor", 3, seed=0)
    prepare(sources[:2], out, config=fast(), progress=False)  # the run "stopped" after two shapes
    (out / "shapes" / "monitor_00001.json").write_text("{ truncated")  # and the second record is damaged
    (out / "shapes" / ".monitor_00002.npz.tmp").write_bytes(b"half a file")  # a temporary left behind
    report = prepare(sources, out, config=fast(), progress=False)
    assert report.cached == ["monitor_00000"] and sorted(report.done) == ["monitor_00001", "monitor_00002"]
    again = prepare(sources, out, config=fast(), progress=False)
    assert sorted(again.cached) == [s.id for s in sources] and not again.done
    changed = prepare(sources, out, config=fast(tolerance=0.01), progress=False)  # other parameters: new key
    assert len(changed.done) == 3


def test_broken_and_bad_user_shapes_are_reported_not_fatal(tmp_path):
    root = tmp_path / "tables"
    user_table(root / "good")
    user_table(root / "wrong_label", top_label="tabletop")
    broken = user_table(root / "broken")
    (broken / "leg_back_right.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    missing = user_table(root / "missing_file")
    (missing / "parts.json").write_text(json.dumps({"top.obj": "top", "gone.obj": "leg_front_left"}))
    (root / "unlabeled.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    report = prepare(folder_sources(root), tmp_path / "ds", config=fast(category="table"), progress=False)
    assert report.done == ["good"]
    reasons = report.failed
    assert "label 'tabletop', which category 'table' does not have" in reasons["wrong_label"]
    assert "NaN or infinite" in reasons["broken"] and "leg_back_right" in reasons["broken"]
    assert "'gone.obj' does not exist" in reasons["missing_file"]
    assert "has no part labels" in reasons["unlabeled"]
    manifest = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert {s["id"]: s["status"] for s in manifest["shapes"]}["broken"] == "failed"
    assert "failed broken" in report.summary()


def test_user_shape_relations_are_analyzed(tmp_path):
    user_table(tmp_path / "in" / "t0")
    prepare(folder_sources(tmp_path / "in"), tmp_path / "ds", config=fast(category="table"), progress=False)
    record = json.loads((tmp_path / "ds" / "shapes" / "t0.json").read_text())
    edges = {(e["supporter"], e["supported"]) for e in record["layout"]["support"]}
    assert ("ground", "leg_front_left") in edges and ("leg_front_left", "top") in edges and len(edges) == 8


@pytest.mark.parametrize("how", ["processes", "threads", "dask", "dask-processes"])
def test_executors_give_the_same_dataset(tmp_path, how):
    """Every executor prepares the same arrays; a shape that cannot be read (a missing folder) is reported
    by name, the others prepared (on a real LocalCluster of two worker processes too)."""
    sources = procedural_sources("guitar", 2, seed=0) + [ShapeSource("broken", "path", path=str(tmp_path / "none"))]
    serial = prepare(sources, tmp_path / "serial", config=fast(), progress=False)
    assert set(serial.failed) == {"broken"} and len(serial.done) == 2
    if how == "processes":
        report = prepare(sources, tmp_path / how, config=fast(), workers=2, progress=False)
    elif how == "threads":
        with ThreadPoolExecutor(2) as pool:
            report = prepare(sources, tmp_path / how, config=fast(), executor=pool, progress=False)
    else:
        distributed = need("distributed")
        processes = how == "dask-processes"
        with distributed.LocalCluster(n_workers=2 if processes else 1, threads_per_worker=1, processes=processes,
                                      dashboard_address=None, silence_logs=50) as cluster, \
                distributed.Client(cluster) as client:
            report = prepare(sources, tmp_path / how, config=fast(), executor=client, progress=False)
    assert sorted(report.done) == sorted(serial.done) and set(report.failed) == {"broken"}
    assert report.failed["broken"] == serial.failed["broken"]
    for sid in serial.done:
        with np.load(tmp_path / "serial" / "shapes" / f"{sid}.npz") as x, np.load(tmp_path / how / "shapes" / f"{sid}.npz") as y:
            if how == "dask-processes":  # dask's nanny starts workers with OMP_NUM_THREADS=1: last-bit rounding
                assert np.allclose(x["features"], y["features"], rtol=0, atol=1e-12)
            else:
                assert np.array_equal(x["features"], y["features"])


def test_prepare_errors(tmp_path):
    with pytest.raises(InvalidInputError, match="`sources` must hold at least one shape"):
        prepare([], tmp_path / "x")
    with pytest.raises(InvalidInputError, match="`workers` must be an integer >= 1; got 0"):
        prepare(procedural_sources("mug", 1), tmp_path / "x", workers=0)
    with pytest.raises(InvalidInputError, match="shape ids must be unique"):
        prepare([ShapeSource("a", "procedural", "mug", 0)] * 2, tmp_path / "x")
    with pytest.raises(InvalidInputError, match="`executor` must be a concurrent.futures.Executor"):
        prepare(procedural_sources("mug", 1), tmp_path / "x", executor=object())
    with pytest.raises(InvalidInputError, match="`category` must be one of"):
        procedural_sources("boat", 3)
    with pytest.raises(InvalidInputError, match="number of procedural shapes must be an integer >= 1"):
        procedural_sources("mug", 0)
    with pytest.raises(InvalidInputError, match="holds no shape"):
        (tmp_path / "empty").mkdir()
        folder_sources(tmp_path / "empty")
    with pytest.raises(InvalidInputError, match="is not a dataset directory"):
        load(tmp_path / "empty")
    entry = prepare_shape(ShapeSource("p", "path", path=str(tmp_path / "nowhere")), fast(), str(tmp_path / "y"))
    assert entry["status"] == "failed" and "does not exist" in entry["reason"]


def test_cli_prepare(tmp_path, capsys):
    out = tmp_path / "ds"
    code = main(["prepare", "mug", "--procedural", "2", "--seed", "5", "-o", str(out), "--resolution", "4.8k",
                 "--quiet", "--preview"])
    assert code == 0
    text = capsys.readouterr().out
    assert "2 shapes ok (2 prepared, 0 from the cache), 0 failed" in text and "shapes/s:" in text
    assert (out / "preview.png").exists() and len(load(out).train) + len(load(out).test) == 2
    assert main(["prepare", "mug", "--procedural", "2", "--category", "car", "-o", str(out)]) == 1
    assert "contradicts the procedural category" in capsys.readouterr().err
    assert main(["prepare", str(tmp_path / "none"), "-o", str(out)]) == 1
    assert "does not exist or is not a folder" in capsys.readouterr().err


def test_sdm_prepare_on_an_existing_dask_scheduler(tmp_path, capsys):
    """`sdm prepare --scheduler ADDRESS` prepares on the cluster's workers (two processes here); the flag
    excludes --workers and names an address nobody answers at."""
    distributed = need("distributed")
    from sdm_core.cli.main import main

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert main(["prepare", "mug", "--procedural", "2", "--resolution", "4.8k", "-o", str(tmp_path / "ds"),
                     "--quiet", "--scheduler", cluster.scheduler_address]) == 0
    assert sorted(p.name for p in (tmp_path / "ds" / "shapes").glob("*.npz")) == ["mug_00000.npz", "mug_00001.npz"]
    capsys.readouterr()
    assert main(["prepare", "mug", "--procedural", "1", "-o", str(tmp_path / "x"), "--scheduler", "tcp://a:1",
                 "--workers", "2"]) == 1
    assert "--scheduler and --workers exclude each other" in capsys.readouterr().err
