"""Generation in bulk: one process, spawned local processes and executors (a dask cluster) write the same
shape folders; a lost task is retried once, then its shapes are reported."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from tests.deps import need
from tests.executors import Lossy

torch = need("torch")

from sdm_core.cli.main import main  # noqa: E402
from sdm_core.exceptions import InvalidInputError  # noqa: E402
from sdm_core.io.shape_folder import read_shape_folder  # noqa: E402
from sdm_core.nets.bulk import generate_many, shape_name  # noqa: E402
from sdm_core.nets.model import SDMNet  # noqa: E402


def boxes(folder):
    layout, parts = read_shape_folder(folder)
    return layout.names, layout.centers, layout.half_sizes, sum(len(m.vertices) for _, _, m in parts)


def same_folders(a, b, names):
    for name in names:
        na, ca, ha, va = boxes(a / name)
        nb, cb, hb, vb = boxes(b / name)
        assert na == nb and va == vb
        assert np.allclose(ca, cb, atol=1e-6) and np.allclose(ha, hb, atol=1e-6)


def test_chunks_in_processes_and_on_an_executor_write_what_one_process_writes(tmp_path, tiny_model):
    rows = generate_many(tiny_model, 5, tmp_path / "one", seed=3, chunksize=2, preview=False)
    assert [r["index"] for r in rows] == list(range(5)) and [r["name"] for r in rows][0] == "shape_000"
    ok = [r["name"] for r in rows if r["status"] == "ok"]
    assert ok, rows
    # the same latents as SDMNet.generate: the same shapes
    direct = SDMNet.load(tiny_model).generate(5, seed=3)
    assert [s.status.value for s in direct] == [r["status"] for r in rows]
    assert [s.refinement.status.value for s in direct if s.refinement] == [r["refinement"] for r in rows
                                                                         if r["refinement"]]
    with ThreadPoolExecutor(2) as pool:
        assert generate_many(tiny_model, 5, tmp_path / "pool", seed=3, chunksize=2, executor=pool,
                             preview=False) == rows
    assert generate_many(tiny_model, 5, tmp_path / "spawned", seed=3, chunksize=2, workers=2, preview=False) == rows
    same_folders(tmp_path / "one", tmp_path / "pool", ok)
    same_folders(tmp_path / "one", tmp_path / "spawned", ok)


def lost_first_chunk(fail):
    """Loses the first `fail` submissions of the chunk that starts at shape 0 (a killed worker)."""
    return Lossy(fail, workers=1, when=lambda args: args[0][0] == 0)


def test_a_lost_task_is_retried_once_then_its_shapes_are_reported(tmp_path, tiny_model):
    with lost_first_chunk(1) as pool:
        rows = generate_many(tiny_model, 3, tmp_path / "a", chunksize=2, executor=pool, preview=False)
    assert "failed" not in {r["status"] for r in rows} and pool.calls == 3
    with lost_first_chunk(2) as pool:  # the first chunk is lost twice: its two shapes reported, the third made
        rows = generate_many(tiny_model, 3, tmp_path / "b", chunksize=2, executor=pool, preview=False)
    assert [r["status"] for r in rows[:2]] == ["failed", "failed"] and rows[2]["status"] != "failed"
    assert rows[0]["message"] == "its task failed twice (RuntimeError: worker lost)"
    assert not (tmp_path / "b" / "shape_000").exists()


def test_bulk_generation_errors(tmp_path, tiny_model):
    with pytest.raises(InvalidInputError, match="`n` must be an integer >= 1; got 0"):
        generate_many(tiny_model, 0, tmp_path)
    with pytest.raises(InvalidInputError, match="`chunksize` must be an integer >= 1; got 0"):
        generate_many(tiny_model, 1, tmp_path, chunksize=0)
    with pytest.raises(InvalidInputError, match="`workers` and `executor` exclude each other"):
        generate_many(tiny_model, 1, tmp_path, workers=2, executor=ThreadPoolExecutor(1))
    with pytest.raises(InvalidInputError, match="is not a model directory \\(no model.json\\)"):
        generate_many(tmp_path, 1, tmp_path / "out")


def test_sdm_generate_on_an_existing_dask_scheduler(tmp_path, capsys, tiny_model):
    distributed = need("distributed")
    assert main(["generate", str(tiny_model), "-n", "3", "-o", str(tmp_path / "one"), "--seed", "1"]) == 0
    one = capsys.readouterr().out
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert main(["generate", str(tiny_model), "-n", "3", "-o", str(tmp_path / "dask"), "--seed", "1",
                     "--scheduler", cluster.scheduler_address]) == 0
    dask = capsys.readouterr().out
    assert one.replace("one", "dask") == dask and (tmp_path / "dask" / "index.png").exists()
    made = sorted(p.name for p in (tmp_path / "one").glob("shape_*"))
    assert made == sorted(p.name for p in (tmp_path / "dask").glob("shape_*"))
    same_folders(tmp_path / "one", tmp_path / "dask", made)
    json.loads((tmp_path / "dask" / made[0] / "layout.json").read_text())  # complete files


def test_the_posterior_sampler_draws_from_the_training_shapes_posterior(tmp_path, tiny_model, mug_data):
    from sdm_core.nets.model import POSTERIOR_FILE

    net = SDMNet.load(tiny_model)
    with np.load(tiny_model / POSTERIOR_FILE) as data:  # written by training: the training shapes, encoded
        assert list(data["ids"]) == list(mug_data.train.ids)
        mu, logvar = data["mu"], data["logvar"]
    oracle = net.encode_arrays([mug_data.arrays(i) for i in mug_data.train.ids]).numpy()
    assert np.allclose(mu, oracle, atol=1e-6) and logvar.shape == mu.shape
    # one normal draw per latent for either sampler: the posterior's is that draw scaled and moved into
    # the posterior of one training shape
    prior = net.sample_latents(40, seed=5).numpy()
    post = net.sample_latents(40, seed=5, sampler="posterior").numpy()
    sigma = np.exp(0.5 * logvar)
    owner = [int(np.argmin(np.abs((post[k] - mu) / sigma - prior[k]).max(axis=1))) for k in range(40)]
    assert np.allclose(post, mu[owner] + sigma[owner] * prior, atol=1e-5)
    assert len(set(owner)) == len(mu)  # 40 uniform picks among 4 shapes reach every one
    # the law of total variance: mean and variance of the mixture of the training posteriors
    many = net.sample_latents(40_000, seed=1, sampler="posterior").numpy().astype(np.float64)
    assert np.allclose(many.mean(axis=0), mu.mean(axis=0), atol=0.05)
    assert np.allclose(many.var(axis=0), mu.var(axis=0) + (sigma ** 2).mean(axis=0), rtol=0.06)
    shapes = net.generate(3, seed=5, sampler="posterior", refine=False)
    again = net.generate(3, seed=5, sampler="posterior", refine=False)
    assert [s.status for s in shapes] == [s.status for s in again]
    assert all(np.array_equal(a.layout.centers, b.layout.centers) for a, b in zip(shapes, again) if a.layout)
    # bulk generation and `sdm generate --sampler posterior` draw the same latents
    rows = generate_many(tiny_model, 3, tmp_path / "bulk", seed=5, sampler="posterior", preview=False)
    assert [r["status"] for r in rows] == [s.status.value for s in net.generate(3, seed=5, sampler="posterior")]
    assert main(["generate", str(tiny_model), "-n", "3", "--seed", "5", "--sampler", "posterior",
                 "-o", str(tmp_path / "cli")]) == 0
    same_folders(tmp_path / "bulk", tmp_path / "cli", [r["name"] for r in rows if r["status"] == "ok"])
    # a saved copy keeps the posterior
    copy = SDMNet.load(net.save(tmp_path / "copy"))
    assert np.array_equal(copy.sample_latents(4, seed=2, sampler="posterior"),
                          net.sample_latents(4, seed=2, sampler="posterior"))


def test_posterior_sampler_errors(tmp_path, tiny_model, mug_data):
    import shutil

    from sdm_core.datasets import load
    from sdm_core.exceptions import CheckpointError
    from sdm_core.nets.model import POSTERIOR_FILE

    model = tmp_path / "model"
    shutil.copytree(tiny_model, model)
    net = SDMNet.load(model)
    with pytest.raises(InvalidInputError, match="sampler must be one of prior, posterior; got 'aggregate'"):
        net.sample_latents(2, sampler="aggregate")
    with pytest.raises(InvalidInputError, match="`n` must be an integer >= 0; got -1"):
        net.generate(-1, sampler="posterior")
    with pytest.raises(SystemExit):  # argparse refuses the choice by name
        main(["generate", str(model), "-o", str(tmp_path / "x"), "--sampler", "aggregate"])
    (model / POSTERIOR_FILE).unlink()  # a model directory from before the posterior file
    with pytest.raises(CheckpointError, match="has no posterior.npz .*write it with `SDMNet.load\\(model\\)"
                                              ".write_posterior\\(load\\(data\\)\\)`, or use sampler='prior'"):
        SDMNet.load(model).sample_latents(2, sampler="posterior")
    assert SDMNet.load(model).sample_latents(2).shape == (2, net.latent_dim)  # the prior needs no file
    written = SDMNet.load(model).write_posterior(mug_data)
    assert np.array_equal(SDMNet.load(model).sample_latents(3, seed=4, sampler="posterior"),
                          SDMNet.load(tiny_model).sample_latents(3, seed=4, sampler="posterior"))
    np.savez(written, ids=np.array(["a"]), mu=np.zeros((1, 3)), logvar=np.zeros((1, 3)))
    with pytest.raises(CheckpointError, match=f"holds means \\(1, 3\\) and log-variances \\(1, 3\\); the model "
                                              f"needs \\(N >= 1, {net.latent_dim}\\) finite arrays"):
        SDMNet.load(model).sample_latents(2, sampler="posterior")
    written.write_bytes(b"not an npz")
    with pytest.raises(CheckpointError, match="posterior.npz is damaged"):
        SDMNet.load(model).sample_latents(2, sampler="posterior")
    other = tmp_path / "other"
    shutil.copytree(mug_data.path, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["split"].update(train=[], test=manifest["split"]["train"] + manifest["split"]["test"])
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InvalidInputError, match="has no training shapes to take the posterior of"):
        net.write_posterior(load(other))
    widened = load(mug_data.path)
    widened.manifest = {**widened.manifest, "slots": widened.slots + ["handle_2"]}
    with pytest.raises(InvalidInputError, match="has slots .*'handle_2'\\], the model .*; give the dataset the "
                                                "model was trained on"):
        net.write_posterior(widened)


def test_generated_shapes_reach_their_supporters_as_the_training_shapes_do(tmp_path, tiny_model, mug_data):
    import shutil

    from sdm_core.datasets import load
    from sdm_core.exceptions import CheckpointError
    from sdm_core.io import layout_from_dict
    from sdm_core.nets.model import training_support_depths
    from sdm_core.support import support_depths
    from sdm_core.support.depth import depths_to_json, edge_depths

    net = SDMNet.load(tiny_model)
    # model.json keeps the depths of the analyzed training layouts (an independent recomputation)
    layouts = [layout_from_dict(mug_data.record(i)["layout"]) for i in mug_data.train.ids]
    assert net.support_depths == support_depths(layouts) and net.support_depths
    assert json.loads((tiny_model / "model.json").read_text())["support_depths"] == json.loads(
        json.dumps(depths_to_json(net.support_depths)))
    ranged = net.generate(6, seed=3)
    plain = net.decode(net.sample_latents(6, seed=3), depths=False)
    assert any(s.status == "ok" for s in ranged)
    for shape, other in zip(ranged, plain):
        if shape.status != "ok":
            continue
        assert all(e.depth is None for e in other.layout.support)
        # the shape's layout is free of generation's prior; its refinement's layout has the ranges
        assert all(e.depth is None for e in shape.layout.support)
        if shape.message:  # refined without the ranges, and it says so
            assert "refined without them" in shape.message and all(e.depth is None for e in shape.layout.support)
            continue
        assert shape.refinement.status.value == "optimal"
        assert any(e.depth for e in shape.refinement.layout.support)
        for kind, depth in edge_depths(shape.layout):
            r = net.support_depths[kind]
            assert r.low - 1e-6 <= depth <= r.high + 1e-6
    # a model directory from before the field: no ranges until write_support_depths
    model = tmp_path / "model"
    shutil.copytree(tiny_model, model)
    doc = json.loads((model / "model.json").read_text())
    del doc["support_depths"]
    (model / "model.json").write_text(json.dumps(doc))
    assert SDMNet.load(model).support_depths == {}
    SDMNet.load(model).write_support_depths(mug_data)
    assert SDMNet.load(model).support_depths == training_support_depths(mug_data) == net.support_depths
    widened = load(mug_data.path)
    widened.manifest = {**widened.manifest, "slots": widened.slots + ["handle_2"]}
    with pytest.raises(InvalidInputError, match="has slots .*'handle_2'\\], the model .*; give the dataset the "
                                                "model was trained on"):
        net.write_support_depths(widened)
    doc["support_depths"] = [{"depth": [1, 0]}]
    (model / "model.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"model.json is damaged or not written by `sdm train` \(InvalidInputError: "
                                              r"`.*model.json: support_depths\[0\]` must hold supporter"):
        SDMNet.load(model)


def test_a_layout_the_depth_ranges_break_is_refined_without_them(tiny_model, monkeypatch):
    net = SDMNet.load(tiny_model)
    z = net.sample_latents(3, seed=3)
    expected = net.decode(z, depths=False)
    # every ranged refinement counts as broken (infeasible or collapsing a part); the plain ones do not
    monkeypatch.setattr("sdm_core.nets.decoding._broken", lambda r: any(e.depth for e in r.layout.support))
    shapes = net.decode(z)
    assert [s.status for s in shapes] == [s.status for s in expected]
    for shape, plain in zip(shapes, expected):
        if shape.status == "ok":
            assert shape.message == ("the training shapes' support depths make this refinement collapse a part; "
                                     "refined without them")
            assert np.array_equal(shape.layout.centers, plain.layout.centers)
            assert not any(e.depth for e in shape.refinement.layout.support)
    # a layout that is broken without the ranges too keeps its ranged refinement, without a message
    monkeypatch.setattr("sdm_core.nets.decoding._broken", lambda r: True)
    assert all(not s.message for s in net.decode(z))
    # the paper's formulation keeps its own band
    monkeypatch.undo()
    for shape in net.decode(z, formulation="paper"):
        if shape.status == "ok":
            assert not any(e.depth for e in shape.refinement.layout.support)


def test_sdm_generate_no_depths_refines_without_the_ranges(tmp_path, tiny_model):
    net = SDMNet.load(tiny_model)
    z = net.sample_latents(3, seed=4)
    assert main(["generate", str(tiny_model), "-n", "3", "--seed", "4", "--no-depths", "-o", str(tmp_path / "off")]) == 0
    assert main(["generate", str(tiny_model), "-n", "3", "--seed", "4", "-o", str(tmp_path / "on")]) == 0
    for folder, shapes in (("off", net.decode(z, depths=False, calibration="prior")),
                           ("on", net.decode(z, calibration="prior"))):
        for k, shape in enumerate(shapes):
            if shape.status != "ok":
                continue
            layout, _ = read_shape_folder(tmp_path / folder / shape_name(k))
            assert np.allclose(layout.centers, shape.layout.centers, atol=1e-6), (folder, k)
    # the two differ: the ranges moved some part
    on, off = net.decode(z), net.decode(z, depths=False)
    assert any(a.status == "ok" and not np.allclose(a.layout.centers, b.layout.centers, atol=1e-6)
               for a, b in zip(on, off))
