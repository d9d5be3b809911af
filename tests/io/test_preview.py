import numpy as np
import pytest

from sdm_core.datasets import make_chair_layout, make_table_layout
from sdm_core.exceptions import InvalidInputError
from sdm_core.io.preview import render_layouts_png


def test_contact_sheet_is_a_png_with_drawn_boxes(tmp_path):
    import matplotlib.image as mpimg

    path = render_layouts_png([make_chair_layout(0), make_table_layout(0)], tmp_path / "sheet.png",
                              titles=["chair", "table"], columns=2)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = mpimg.imread(path)
    assert image.shape[1] > image.shape[0]  # two columns, one row
    # not blank: a good share of pixels are coloured (boxes), not white
    coloured = np.mean(np.abs(image[..., :3] - 1.0).sum(axis=2) > 0.3)
    assert 0.02 < coloured < 0.8


def test_preview_errors(tmp_path):
    with pytest.raises(InvalidInputError, match=r"`layouts` must hold at least one layout; got none"):
        render_layouts_png([], tmp_path / "x.png")
    with pytest.raises(InvalidInputError, match=r"`titles` must have one entry per layout \(1\); got 2"):
        render_layouts_png([make_chair_layout(0)], tmp_path / "x.png", titles=["a", "b"])
    assert not (tmp_path / "x.png").exists()


def test_mesh_sheet_draws_shaded_meshes(tmp_path):
    import matplotlib.image as mpimg
    import trimesh

    from sdm_core.io.preview import render_meshes_png

    parts = [trimesh.creation.box([1, 0.1, 1]).apply_translation([0, 1, 0]), trimesh.creation.cylinder(0.1, 1.0)]
    path = render_meshes_png([parts, trimesh.creation.icosphere(2)], tmp_path / "m.png", titles=["a", "b"], columns=2)
    image = mpimg.imread(path)
    assert image.shape[1] > image.shape[0]
    coloured = np.mean(np.abs(image[..., :3] - 1.0).sum(axis=2) > 0.3)
    assert 0.02 < coloured < 0.8
    with pytest.raises(InvalidInputError, match="`panels` must hold at least one mesh per panel"):
        render_meshes_png([[]], tmp_path / "y.png")
    with pytest.raises(InvalidInputError, match=r"`titles` must have one entry per panel \(1\); got 0"):
        render_meshes_png([parts], tmp_path / "y.png", titles=[])
    assert not (tmp_path / "y.png").exists()
