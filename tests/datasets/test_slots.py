"""Slots from the data: real chairs with eight stretchers are prepared (widened, merged or refused by
flag), and the dataset's slots travel into the model."""

import json

import numpy as np
import pytest
import trimesh

from sdm_core.datasets.dataset import load
from sdm_core.datasets.preparation import folder_sources, prepare
from sdm_core.exceptions import InvalidInputError
from tests.datasets.test_preparation import fast


def box(center, extents):
    return trimesh.creation.box(extents=extents).apply_translation(center)


def stretcher_pieces():
    """Four stretchers, each cut into two pieces that touch (no two stretchers touch each other)."""
    pieces = []
    for x in (-0.4, 0.4):  # side stretchers, low
        pieces += [box([x, 0.15, z], [0.04, 0.04, 0.3]) for z in (-0.15, 0.15)]
    for z in (-0.3, 0.3):  # front and back stretchers, higher
        pieces += [box([x, 0.25, z], [0.4, 0.04, 0.04]) for x in (-0.2, 0.2)]
    return pieces


def chair(folder, stretchers):
    folder.mkdir(parents=True)
    box([0, 0.475, 0], [0.9, 0.05, 0.7]).export(folder / "seat.obj")
    box([0, 0.8, -0.325], [0.9, 0.6, 0.05]).export(folder / "back.obj")
    for name, x, z in (("leg_front_left", -0.4, 0.3), ("leg_front_right", 0.4, 0.3),
                       ("leg_back_left", -0.4, -0.3), ("leg_back_right", 0.4, -0.3)):
        box([x, 0.225, z], [0.05, 0.45, 0.05]).export(folder / f"{name}.obj")
    for k, mesh in enumerate(stretchers):
        mesh.export(folder / f"stretcher_{k}.obj")
    return folder


@pytest.fixture(scope="module")
def chairs(tmp_path_factory):
    root = tmp_path_factory.mktemp("chairs") / "in"
    chair(root / "eight_a", stretcher_pieces())
    chair(root / "eight_b", stretcher_pieces())
    chair(root / "two", stretcher_pieces()[:2])
    return root


def test_widen_by_default_prepares_every_chair_and_the_model_follows(chairs, tmp_path, capsys):
    from sdm_core.cli.prepare import _print_slots

    out = tmp_path / "data"
    report = prepare(folder_sources(chairs), out, config=fast(category="chair"), progress=False)
    assert report.n_ok == 3 and not report.failed
    _print_slots(out)  # what `sdm prepare` prints after its summary
    assert capsys.readouterr().out == "slots: 'stretcher' widened from 4 to 8 for this dataset (recorded in manifest.json)\n"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["slots_policy"] == "widen" and manifest["slots_widened"] == {"stretcher": [4, 8]}
    assert manifest["category_spec"]["max_count"]["stretcher"] == 8
    assert [s for s in manifest["slots"] if s.startswith("stretcher")] == [f"stretcher_{k}" for k in range(8)]
    ds = load(out)
    n = ds.spec.n_slots
    assert n == 8 + 10 - 1 and ds.spec.max_count["stretcher"] == 8
    first = ds.arrays("eight_a")
    assert first["structure"].shape == (n, 2 * n + 9)
    stretcher_slots = sorted(int(s) for s, label in zip(first["slots"], first["part_labels"]) if label == "stretcher")
    assert len(set(stretcher_slots)) == 8 and stretcher_slots == list(range(stretcher_slots[0], stretcher_slots[0] + 8))
    # the networks follow the dataset's slots: a tiny model carries the widened category
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig

    model = train_separate(ds, tmp_path / "model", TrainConfig(partvae_steps=2, spvae_steps=2, batch_size=2))
    doc = json.loads((model / "model.json").read_text())
    assert doc["category_spec"]["max_count"]["stretcher"] == 8 and len(doc["slots"]) == n
    net = SDMNet.load(model)
    assert net.spec.n_slots == n and net.spvae.config.input_dim == n * (2 * n + 9 + 64)
    z = net.encode(chairs / "eight_b")  # a shape with eight stretchers encodes into the model's slots
    assert z.shape == (128,)


def test_merge_joins_the_nearest_parts_of_a_label(chairs, tmp_path):
    out = tmp_path / "data"
    sources = [s for s in folder_sources(chairs) if s.id in ("eight_a", "two")]
    report = prepare(sources, out, config=fast(category="chair", slots="merge"), progress=False)
    assert report.n_ok == 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["slots_widened"] == {} and manifest["category_spec"]["max_count"]["stretcher"] == 4
    entry = {e["id"]: e for e in manifest["shapes"]}
    assert entry["two"]["merged"] == []
    # the pieces that touch are merged, in pairs: 1 into 0, 3 into 2, ...
    assert entry["eight_a"]["merged"] == ["stretcher_1 into stretcher_0", "stretcher_3 into stretcher_2",
                                          "stretcher_5 into stretcher_4", "stretcher_7 into stretcher_6"]
    record = json.loads((out / "shapes" / "eight_a.json").read_text())
    got = {p["name"]: (np.array(p["center"]), np.array(p["half_size"])) for p in record["layout"]["parts"]
           if p["label"] == "stretcher"}
    pieces = stretcher_pieces()
    scale, offset = record["normalization"]["scale"], np.array(record["normalization"]["offset"])
    for k in range(4):  # oracle: each merged part's box is the union of its two pieces' boxes
        lo = np.minimum(pieces[2 * k].bounds[0], pieces[2 * k + 1].bounds[0])
        hi = np.maximum(pieces[2 * k].bounds[1], pieces[2 * k + 1].bounds[1])
        center, half = got[f"stretcher_{2 * k}"]
        assert np.allclose(center, ((lo + hi) / 2 - offset) * scale, atol=1e-6)
        assert np.allclose(half, (hi - lo) / 2 * scale, atol=1e-6)


def test_refuse_fails_only_the_over_full_shapes_with_the_reason(chairs, tmp_path):
    out = tmp_path / "data"
    sources = [s for s in folder_sources(chairs) if s.id in ("eight_a", "two")]
    report = prepare(sources, out, config=fast(category="chair", slots="refuse"), progress=False)
    assert report.n_ok == 1 and list(report.failed) == ["eight_a"]
    assert report.failed["eight_a"] == (
        "LayoutError: the shape has more parts of a label than category 'chair' has slots ('stretcher': 8 parts, "
        "4 slot(s)) and the slot policy is 'refuse'; prepare with --slots widen (more slots for this dataset) or "
        "--slots merge (nearest parts merged)")
    assert not (out / "shapes" / "eight_a.npz").exists()
    with pytest.raises(InvalidInputError, match=r"`slots` must be one of 'widen', 'merge', 'refuse'; got 'grow'"):
        prepare(sources, tmp_path / "x", config=fast(category="chair", slots="grow"), progress=False)
