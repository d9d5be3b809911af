"""The whole-method demo at a tiny scale: every stage runs and writes what the README promises."""

import json

import pytest

pytest.importorskip("torch")

from sdm_core.cli.main import main  # noqa: E402
from sdm_core.io.shape_folder import read_shape_folder  # noqa: E402


def test_demo_runs_every_stage_on_a_tiny_collection(tmp_path, capsys):
    out = tmp_path / "demo"
    args = ["demo", "-o", str(out), "--category", "mug", "--shapes", "5", "--quick", "--workers", "1",
            "--partvae-steps", "3", "--spvae-steps", "4"]
    assert main(args) == 0
    text = capsys.readouterr().out
    for stage in ("[1/5]", "[2/5]", "[3/5]", "[4/5]", "[5/5]"):
        assert stage in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["prepared"] == 5 and summary["train_shapes"] + summary["held_out_shapes"] == 5
    assert summary["schedule"]["partvae_steps"] == 3 and summary["schedule"]["spvae_steps"] == 4
    assert summary["layouts"]["optimal"] == summary["layouts"]["refined"]
    assert summary["layouts"]["max_violation_after"] < 1e-9
    rec = summary["reconstruction"]
    assert rec["split"] == "test" and len(rec["per_shape"]) == rec["shapes"] == summary["held_out_shapes"]
    assert len(summary["generated"]) == 8 and len(summary["interpolation"]) == 8
    for row in summary["generated"]:
        if row["status"] == "ok":
            layout, parts = read_shape_folder(out / "generated" / row["name"])
            assert sorted(n for n, _, _ in parts) == sorted(row["parts"])
            assert layout.extra["refinement"]["status"] == row["refinement"]
        else:
            assert not (out / "generated" / row["name"]).exists()
    assert (out / "model" / "model.json").exists() and (out / "data" / "manifest.json").exists()
    if any(r["status"] == "ok" for r in summary["generated"]):
        assert (out / "index.png").read_bytes()[:4] == b"\x89PNG"
    # a second run reuses the prepared data and the finished checkpoints
    assert main(args) == 0
    assert "5 from the cache" in capsys.readouterr().out


def test_demo_rejects_too_few_shapes(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path), "--shapes", "2"]) == 1
    assert "--shapes must be >= 4" in capsys.readouterr().err
