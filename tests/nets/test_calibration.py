"""The latent calibration of generated shapes: the decoded part latents of a sampler's draws mapped onto the
training parts' moments, checked against moments computed from the training data directly."""

import io
import shutil

import numpy as np
import pytest

from tests.deps import need

torch = need("torch")

from sdm_core.cli.main import main  # noqa: E402
from sdm_core.datasets.dataset import normalize_features  # noqa: E402
from sdm_core.exceptions import CheckpointError, InvalidInputError  # noqa: E402
from sdm_core.io.shape_folder import read_shape_folder  # noqa: E402
from sdm_core.nets.bulk import shape_name  # noqa: E402
from sdm_core.nets.calibration import (  # noqa: E402
    CALIBRATION_DRAWS,
    CALIBRATION_SEED,
    MIN_DECODED,
    SCALE_LIMITS,
    calibration_table,
)
from sdm_core.nets.model import POSTERIOR_FILE, SDMNet  # noqa: E402
from sdm_core.support import vector_blocks  # noqa: E402


def training_part_latents(net, dataset) -> dict:
    """The oracle: every training part encoded on its own by its label's PartVAE (its latent mean)."""
    out = {}
    for i in dataset.train.ids:
        arrays = dataset.arrays(i)
        for feats, label in zip(arrays["features"], arrays["part_labels"]):
            x = normalize_features(feats[None], net.minimum[str(label)], net.maximum[str(label)])
            with torch.no_grad():
                mu, _ = net.partvaes[str(label)].encode(torch.as_tensor(x))
            out.setdefault(str(label), []).append(mu[0].numpy().astype(np.float64))
    return {label: np.stack(v) for label, v in out.items()}


@pytest.mark.parametrize("sampler", ["prior", "posterior"])
def test_calibrated_draws_have_the_training_parts_mean_and_spread(tiny_model, mug_data, sampler):
    net = SDMNet.load(tiny_model)
    truth = training_part_latents(net, mug_data)
    assert set(net.latent_calibration(sampler)) == set(truth) == {"body", "handle"}
    n = net.spec.n_slots
    blocks = vector_blocks(n)
    latent = blocks.latent
    with torch.no_grad():
        reps = net.spvae.decode(net.sample_latents(CALIBRATION_DRAWS, seed=CALIBRATION_SEED, sampler=sampler))
    reps = reps.numpy().reshape(CALIBRATION_DRAWS, n, -1)
    calibrated = net.calibrate_vectors(reps, sampler=sampler)
    assert np.array_equal(calibrated[:, :, :latent.start], reps[:, :, :latent.start])  # the structure is kept
    for s, (label, _) in enumerate(net.spec.slots):
        on = reps[:, s, blocks.existence] > 0.5  # the tiny model's existence is pinned: every slot exists
        assert on.all()
        got = calibrated[on, s][:, latent].astype(np.float64)
        assert np.allclose(got.mean(axis=0), truth[label].mean(axis=0), atol=1e-4)
        # the spread of the training parts, where the scale that takes it there is within the guard's limits
        # (this barely trained model decodes almost no spread: most of its scales are clipped)
        spread = np.concatenate([reps[:, t][:, latent] for t, (other, _) in enumerate(net.spec.slots)
                                 if other == label]).astype(np.float64).std(axis=0)
        wanted = np.clip(truth[label].std(axis=0) / spread, *SCALE_LIMITS) * spread
        assert np.allclose(got.std(axis=0), wanted, rtol=1e-4, atol=1e-5)


def test_generate_calibrates_by_default_and_decodes_as_the_paper_without(tiny_model):
    net = SDMNet.load(tiny_model)
    z = net.sample_latents(3, seed=5)
    paper = net.generate(3, seed=5, calibrate=False)
    calibrated = net.generate(3, seed=5)
    for got, want in ((paper, net.decode(z)), (calibrated, net.decode(z, calibration="prior"))):
        assert [s.status for s in got] == [s.status for s in want] == ["ok"] * 3
        for a, b in zip(got, want):
            assert all(np.allclose(m.vertices, m2.vertices, rtol=0, atol=1e-9) for (_, _, m), (_, _, m2) in zip(a.parts, b.parts))
    assert any(not np.allclose(m.vertices, m2.vertices) for a, b in zip(paper, calibrated)
               for (_, _, m), (_, _, m2) in zip(a.parts, b.parts))


def test_a_model_without_stored_part_latents_generates_as_the_paper_until_write_posterior(tmp_path, tiny_model,
                                                                                          mug_data):
    model = tmp_path / "model"
    shutil.copytree(tiny_model, model)
    with np.load(model / POSTERIOR_FILE) as data:  # a posterior file from before the part latents
        kept = {k: data[k] for k in ("ids", "mu", "logvar")}
    buffer = io.BytesIO()
    np.savez(buffer, **kept)
    (model / POSTERIOR_FILE).write_bytes(buffer.getvalue())
    net = SDMNet.load(model)
    assert net.latent_calibration("prior") == {}
    plain, same = net.generate(2, seed=1, calibrate=False), net.generate(2, seed=1)
    for a, b in zip(plain, same, strict=True):
        assert len(a.parts) == len(b.parts) > 0
        assert all(np.array_equal(m.vertices, m2.vertices) for (_, _, m), (_, _, m2) in zip(a.parts, b.parts))
    net.write_posterior(mug_data)
    assert set(net.latent_calibration("prior")) == {"body", "handle"}


def test_calibration_errors(tmp_path, tiny_model):
    net = SDMNet.load(tiny_model)
    with pytest.raises(InvalidInputError, match="sampler must be one of prior, posterior; got 'uniform'"):
        net.latent_calibration("uniform")
    with pytest.raises(InvalidInputError, match=r"representation vectors must have shape \(B, 2, 77\); got \(4, 2, 9\)"):
        net.calibrate_vectors(np.zeros((4, 2, 9)))
    with pytest.raises(InvalidInputError, match=r"calibration must be None or a sampler \(prior, posterior\), the one "
                                                r"the latents were drawn by; got True"):
        net.decode(net.sample_latents(1), calibration=True)
    model = tmp_path / "model"
    shutil.copytree(tiny_model, model)
    with np.load(model / POSTERIOR_FILE) as data:
        kept = {k: data[k] for k in data.files}
    kept["part_latents"] = kept["part_latents"][:, :1]
    buffer = io.BytesIO()
    np.savez(buffer, **kept)
    (model / POSTERIOR_FILE).write_bytes(buffer.getvalue())
    with pytest.raises(CheckpointError, match=r"holds part latents \(\d+, 1, 64\) and a mask \(\d+, 2\); the model "
                                              r"needs \(N, 2, d\) finite latents"):
        SDMNet.load(model).latent_calibration("prior")
    for damage, message in (
            (lambda d: {**d, "part_latents": d["part_latents"][:, :, :8]},
             r"holds part latents of width \[8\]; the model's PartVAEs have 64: write it again"),
            (lambda d: {k: v for k, v in d.items() if k != "part_filled"},
             r"posterior.npz is damaged \(KeyError: .*part_filled.*\); write it again with `SDMNet.write_posterior`")):
        buffer = io.BytesIO()
        np.savez(buffer, **damage(dict(kept, part_latents=np.zeros((len(kept["mu"]), 2, 64)))))
        (model / POSTERIOR_FILE).write_bytes(buffer.getvalue())
        with pytest.raises(CheckpointError, match=message):
            SDMNet.load(model).latent_calibration("prior")


def test_sdm_generate_no_calibration_decodes_as_the_paper(tmp_path, tiny_model):
    net = SDMNet.load(tiny_model)
    assert main(["generate", str(tiny_model), "-n", "2", "--seed", "6", "--no-calibration", "-o", str(tmp_path / "off")]) == 0
    assert main(["generate", str(tiny_model), "-n", "2", "--seed", "6", "-o", str(tmp_path / "on")]) == 0
    for folder, calibrate in (("off", False), ("on", True)):
        for k, shape in enumerate(net.generate(2, seed=6, calibrate=calibrate)):
            _, parts = read_shape_folder(tmp_path / folder / shape_name(k))
            assert len(parts) == len(shape.parts)
            for (name, _, mesh), (name2, _, mesh2) in zip(sorted(parts, key=lambda p: p[0]),
                                                           sorted(shape.parts, key=lambda p: p[0])):
                assert name == name2 and np.allclose(mesh.vertices, mesh2.vertices, atol=1e-5), (folder, k, name)


def test_the_calibration_table_against_its_formula_with_its_guards():
    rng = np.random.default_rng(0)
    slots = (("leg", 0), ("leg", 1), ("cap", 0), ("rare", 0))
    latent = slice(2, 6)
    reps = rng.normal(0.0, 0.5, (200, 4, 6))
    reps[:, :, latent] += [1.0, -2.0, 0.0, 3.0]
    reps[:, 0, 2 + 3] = 7.0  # a dimension the draws do not vary in slot 0 (slot 1 varies it)
    exists = np.ones((200, 4), bool)
    exists[:, 1] = False  # the legs' decoded parts: slot 0 only
    exists[MIN_DECODED - 1:, 3] = False  # too few decoded "rare" parts
    trained = {"leg": rng.normal(0.0, 2.0, (30, 4)), "cap": rng.normal(5.0, 1e-4, (10, 4)), "rare": rng.normal(size=(9, 4)),
               "unseen": rng.normal(size=(5, 4))}
    table = calibration_table(trained, reps, exists, slots, latent)
    assert set(table) == {"leg", "cap"}
    dec = reps[:, 0, latent]
    spread = dec.std(axis=0)
    scale, offset = table["leg"]
    assert scale[3] == 1.0 and spread[3] == 0.0  # no spread to measure: scale 1, the mean still moved
    assert np.allclose(scale[:3], trained["leg"].std(axis=0)[:3] / spread[:3])
    assert np.allclose(dec * scale + offset, (dec - dec.mean(axis=0)) * scale + trained["leg"].mean(axis=0))
    assert np.allclose(table["cap"][0], SCALE_LIMITS[0])  # the caps' training spread is 1e-4 of the draws': clipped
