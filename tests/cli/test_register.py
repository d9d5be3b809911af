import numpy as np
import trimesh

from sdm_core.cli.main import main
from sdm_core.io.meshes import load_mesh


def test_register_writes_mesh_features_and_picture(tmp_path, capsys):
    part = tmp_path / "leg_0.obj"
    trimesh.creation.cylinder(radius=0.1, height=1.0).export(part)
    out, feats, png = tmp_path / "reg.obj", tmp_path / "f.npy", tmp_path / "p.png"
    code = main(["register", str(part), "-o", str(out), "--resolution", "4.8k", "--features", str(feats),
                 "--png", str(png)])
    assert code == 0
    mesh = load_mesh(out)
    assert len(mesh.faces) == 4800 and mesh.is_watertight
    assert np.load(feats).shape == (2402, 9)
    assert png.read_bytes()[:4] == b"\x89PNG"
    text = capsys.readouterr().out
    assert "leg_0: 4.8k template, chamfer" in text and "flipped" in text


def test_register_errors_exit_1(tmp_path, capsys):
    out = tmp_path / "reg.obj"
    assert main(["register", str(tmp_path / "none.obj"), "-o", str(out)]) == 1
    assert "does not exist" in capsys.readouterr().err
    flat = tmp_path / "seat.obj"
    trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 0, 1]], [[0, 1, 2]]).export(flat)
    assert main(["register", str(flat), "-o", str(out), "--resolution", "4.8k"]) == 1
    assert "zero volume" in capsys.readouterr().err
    assert main(["register", str(flat), "-o", str(out), "--resolution", "1k"]) == 1
    assert "resolution must be one of" in capsys.readouterr().err
    assert main(["register", str(flat), "-o", str(tmp_path / "x.txt"), "--min-extent", "0.01",
                 "--resolution", "4.8k"]) == 1
    assert "suffix must be one of" in capsys.readouterr().err
    assert main(["register", str(flat), "-o", str(out), "--features", "f.txt"]) == 1
    assert "--features must name a .npy file" in capsys.readouterr().err
    assert not out.exists()
