"""`sdm fit` end to end on categories no built-in has, defined only in JSON: a ceiling lamp (parts hang
from above) and a bookcase (boards held from the side); then `sdm generate` on the model it wrote."""

import json

import numpy as np
import pytest
import trimesh

from sdm_core.cli.main import main
from sdm_core.io.shape_folder import read_shape_folder
from tests.nets.test_nets import _pin_existence

LAMP = {"format": "sdm-category", "version": 1, "name": "ceiling_lamp", "labels": ["canopy", "rod", "shade"],
        "anchors": ["ceiling"],
        "support": [{"supporter": "canopy", "supported": "rod", "kind": "above"},
                    {"supporter": "rod", "supported": "shade", "kind": "above"}]}
BOOKCASE = {"format": "sdm-category", "version": 1, "name": "bookcase", "labels": ["side_left", "side_right", "board"],
            "partners": {"side_left": "side_right"}, "max_count": {"board": 3},
            "support": [{"supporter": "ground", "supported": "side_left", "kind": "below"},
                        {"supporter": "ground", "supported": "side_right", "kind": "below"},
                        {"supporter": "side_left", "supported": "board", "kind": "side", "axis": "x"},
                        {"supporter": "side_right", "supported": "board", "kind": "side", "axis": "x"}]}


def box(center, extents):
    return trimesh.creation.box(extents=extents).apply_translation(center)


def lamps(root):
    for k in range(4):
        folder = root / f"lamp_{k}"
        folder.mkdir(parents=True)
        rod = 0.8 + 0.2 * k
        box([0, 2.0, 0], [0.3, 0.08, 0.3]).export(folder / "canopy.obj")
        box([0, 1.96 - rod / 2, 0], [0.04, rod, 0.04]).export(folder / "rod.obj")
        box([0, 1.96 - rod - 0.2, 0], [0.5 + 0.05 * k, 0.4, 0.5 + 0.05 * k]).export(folder / "shade.obj")


def bookcases(root):
    for k in range(4):
        folder = root / f"case_{k}"
        folder.mkdir(parents=True)
        width, height = 0.8 + 0.1 * k, 1.6 + 0.1 * k
        box([-width / 2 - 0.02, height / 2, 0], [0.04, height, 0.3]).export(folder / "side_left.obj")
        box([width / 2 + 0.02, height / 2, 0], [0.04, height, 0.3]).export(folder / "side_right.obj")
        for b in range(2 + k % 2):
            box([0, 0.3 + 0.5 * b, 0], [width, 0.03, 0.3]).export(folder / f"board_{b}.obj")


TINY = ["--quick", "--partvae-steps", "2", "--spvae-steps", "3", "--generate", "2", "--quiet"]


@pytest.mark.parametrize("name, doc, make, kind", [("lamp", LAMP, lamps, "above"), ("bookcase", BOOKCASE, bookcases, "side")])
def test_a_json_only_category_goes_through_fit_and_generate(tmp_path, capsys, name, doc, make, kind):
    make(tmp_path / "shapes")
    (tmp_path / f"{name}.json").write_text(json.dumps(doc))
    model = tmp_path / "model"
    args = ["fit", str(tmp_path / "shapes"), "-o", str(model), "--category-file", str(tmp_path / f"{name}.json"), *TINY]
    assert main(args + (["--no-png"] if name == "bookcase" else [])) == 0
    printed = capsys.readouterr().out
    assert "shapes used: 4 (3 to train, 1 held out); refused: 0" in printed and "time per stage: prepare" in printed
    summary = json.loads((model / "fit_summary.json").read_text())
    assert summary["category"] == doc["name"] and summary["prepare"]["ok"] == 4 and len(summary["generated"]) == 2
    assert set(summary["seconds"]) == {"prepare", "train", "generate_and_evaluate", "total"}
    manifest = json.loads((model / "data" / "manifest.json").read_text())
    assert manifest["category"] == doc["name"] and manifest["category_spec"]["labels"] == doc["labels"]
    # the analysis read the category's kind of structure from the meshes
    record = json.loads((model / "data" / "shapes" / f"{sorted(manifest['split']['train'])[0]}.json").read_text())
    kinds = {e["kind"] for e in record["layout"]["support"]}
    assert kind in kinds
    if name == "lamp":
        assert not any(e["supporter"] == "ground" for e in record["layout"]["support"])  # it hangs from the ceiling
        assert (model / "index.png").read_bytes()[:4] == b"\x89PNG"
    doc_model = json.loads((model / "model.json").read_text())
    assert doc_model["category"] == doc["name"] and doc_model["category_spec"]["labels"] == doc["labels"]
    # the model carries its category: generate needs no flag; every slot made to exist, so shapes decode
    n = len(doc_model["slots"])
    _pin_existence(model, n)
    assert main(["generate", str(model), "-n", "2", "-o", str(tmp_path / "gen")]) == 0
    layout, parts = read_shape_folder(sorted((tmp_path / "gen").glob("shape_*"))[0])
    assert {p.label for p in layout.parts} <= set(doc["labels"]) and layout.category == doc["name"]
    assert layout.extra["refinement"]["status"] == "optimal"
    # a training shape's own representation decodes to its structure under the user category's table
    from sdm_core.datasets import load
    from sdm_core.nets.model import SDMNet

    net, data = SDMNet.load(model), load(model / "data")
    structure = data.arrays(data.train.ids[0])["structure"]
    vectors = np.concatenate([structure, np.zeros((n, 64), np.float32)], axis=1)[None]
    decoded = net.decode_vectors(vectors)[0]
    assert decoded.status == "ok" and decoded.refinement.status.value == "optimal"
    assert record["id"] == data.train.ids[0]
    assert {(e.supporter, e.supported, e.kind.value) for e in decoded.layout.support} == \
        {(e["supporter"], e["supported"], e["kind"]) for e in record["layout"]["support"]}
    # a re-run resumes: nothing prepared again
    assert main(args + ["--no-png"]) == 0
    assert "(0 prepared, 4 from the cache)" in capsys.readouterr().out


def test_fit_errors(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["fit", str(tmp_path / "nothing"), "-o", str(tmp_path / "m"), "--category", "chair"]) == 1
    assert "is not a folder (a PartNet data_v0 folder or a folder of part folders)" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "empty"), "-o", str(tmp_path / "m")]) == 1
    assert "give the shapes' category: --category NAME, --category-file FILE" in capsys.readouterr().err
    assert main(["fit", "lamp", "--procedural", "4", "-o", str(tmp_path / "m")]) == 1
    assert "--procedural needs a built-in category as INPUT; got 'lamp'" in capsys.readouterr().err


def test_analyze_and_edit_take_a_category_file_or_a_category_json_in_the_folder(tmp_path, capsys):
    lamps(tmp_path / "shapes")
    (tmp_path / "lamp.json").write_text(json.dumps(LAMP))
    folder = tmp_path / "shapes" / "lamp_0"
    assert main(["analyze", str(folder), "--category-file", str(tmp_path / "lamp.json"), "-o", str(tmp_path / "a.json")]) == 0
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["category"] == "ceiling_lamp"
    assert {(e["supporter"], e["supported"], e["kind"]) for e in doc["support"]} == {("canopy", "rod", "above"),
                                                                                    ("rod", "shade", "above")}
    (folder / "category.json").write_text(json.dumps(LAMP))  # found without a flag
    assert main(["analyze", str(folder), "-o", str(tmp_path / "b.json")]) == 0
    assert json.loads((tmp_path / "b.json").read_text())["support"] == doc["support"]
    assert main(["edit", str(folder), "-o", str(tmp_path / "edited"), "--move", "shade", "x=0.1", "--no-png"]) == 0
    layout, _ = read_shape_folder(tmp_path / "edited")
    assert layout.part("shade").center[0] == pytest.approx(0.1)
    with pytest.raises(SystemExit) as usage:
        main(["analyze", str(folder), "--category", "chair", "--category-file", "x.json", "-o", "c.json"])
    assert usage.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
