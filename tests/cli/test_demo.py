"""The whole-method demo at a tiny scale: every stage runs and writes what the README promises."""

import json

from sdm_core.cli.main import main
from sdm_core.io.shape_folder import read_shape_folder
from tests.deps import need

need("torch")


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
    ok = [g for g in summary["generated"] if g["status"] == "ok"]
    assert all(g["violations"] == [] for g in ok)  # valid by construction
    assert summary["validity"] == {"valid": len(ok), "generated": 8, "share": len(ok) / 8}
    decoded = 0
    for folder, rows in (("generated", summary["generated"]), ("interpolation", summary["interpolation"])):
        for row in rows:
            if row["status"] == "ok":
                layout, parts = read_shape_folder(out / folder / row["name"])
                assert sorted(n for n, _, _ in parts) == sorted(row["parts"]) and row["parts"]
                assert layout.extra["refinement"]["status"] == row["refinement"] == "optimal"
                assert row["violation_after"] < 1e-9
                decoded += 1
            else:
                assert row["status"] == "no_parts" and row["message"] == "no part exists in the decoded vector"
                assert not (out / folder / row["name"]).exists()
    # a 4-step SP-VAE decodes nothing from the prior yet, but the interpolation between two encoded mugs
    # decodes: the files of at least those shapes are checked (seeded, so the count is fixed)
    assert decoded >= 6, decoded
    assert (out / "model" / "model.json").exists() and (out / "data" / "manifest.json").exists()
    assert (out / "index.png").read_bytes()[:4] == b"\x89PNG"  # the contact sheet, with the decoded shapes
    # a second run reuses the prepared data and the finished checkpoints
    assert main(args) == 0
    assert "5 from the cache" in capsys.readouterr().out


def test_demo_rejects_too_few_shapes(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path), "--shapes", "2"]) == 1
    assert "--shapes must be >= 4" in capsys.readouterr().err
