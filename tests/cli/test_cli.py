import json
import subprocess
import sys
from pathlib import Path

import pytest

from sdm_core.cli.main import main
from sdm_core.datasets import CHAIR_VARIANTS, TABLE_VARIANTS, make_chair_layout
from sdm_core.io import layout_to_dict, read_layout, write_layout

DATA = Path(__file__).parents[1] / "io" / "data" / "structurenet_chair.json"


def test_validate_prints_a_summary(tmp_path, capsys):
    path = write_layout(make_chair_layout(1, base="legs", arms=True, stretchers="h"), tmp_path / "c.json")
    assert main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "valid sdm-layout v1" in out and "11 parts" in out
    assert "-> seat [below]" in out and "-> stretcher_2 [side x]" in out
    assert "symmetry: arm_left <-> arm_right" in out
    assert "equal length along y: leg_front_left, leg_front_right, leg_back_left, leg_back_right" in out


def test_validate_bad_file_exits_1_with_the_error(tmp_path, capsys):
    doc = layout_to_dict(make_chair_layout(0))
    doc["support"][0]["supported"] = "desk"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["validate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "error:" in err and "`support[0].supported` must name a part of the layout; got 'desk'" in err


def test_validate_checks_labels_against_the_category(tmp_path, capsys):
    doc = layout_to_dict(make_chair_layout(0))
    doc["parts"][0]["label"] = "cushion"
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    assert main(["validate", str(path)]) == 1
    assert "`parts[0].label` must be a label of category 'chair'; got 'cushion'" in capsys.readouterr().err
    assert main(["validate", str(path), "--ignore-labels"]) == 0
    capsys.readouterr()
    doc["category"] = "sofa"
    path.write_text(json.dumps(doc))
    assert main(["validate", str(path)]) == 0
    assert "labels not checked: category 'sofa' is not built in" in capsys.readouterr().out
    cat = tmp_path / "sofa.json"
    cat.write_text(json.dumps({"format": "sdm-category", "version": 1, "name": "sofa", "labels": ["seat"]}))
    assert main(["validate", str(path), "--category-file", str(cat)]) == 1
    assert "must be a label of category 'sofa'" in capsys.readouterr().err


def test_convert_structurenet(tmp_path, capsys):
    out = tmp_path / "chair.json"
    assert main(["convert", str(DATA), "-o", str(out), "--category", "chair"]) == 0
    text = capsys.readouterr().out
    assert "warning: " in text and f"wrote {out}" in text
    layout = read_layout(out)
    assert layout.category == "chair" and "leg_front_left" in layout.names


def test_convert_missing_input_exits_1(tmp_path, capsys):
    assert main(["convert", str(tmp_path / "nope.json"), "-o", str(tmp_path / "o.json")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


def test_demo_writes_valid_layouts_and_a_picture(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path / "demo"), "--layouts-only"]) == 0
    out = capsys.readouterr().out
    files = sorted((tmp_path / "demo" / "layouts").glob("*.json"))
    n = 2 * (len(CHAIR_VARIANTS) + len(TABLE_VARIANTS))  # one clean and one perturbed layout per variant
    assert len(files) == n and f"wrote {n} sdm-layout files" in out
    assert {read_layout(f).category for f in files} == {"chair", "table"}
    assert (tmp_path / "demo" / "layouts.png").read_bytes()[:4] == b"\x89PNG"


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit, match="^2$"):
        main([])
    assert "the following arguments are required: COMMAND" in capsys.readouterr().err


def test_console_script_runs():
    result = subprocess.run([sys.executable, "-m", "sdm_core.cli.main", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "validate" in result.stdout and "convert" in result.stdout
