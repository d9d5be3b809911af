"""PartNet import: fixtures in PartNet's own format (the merged tree JSON and OBJ pieces), built from
procedural shapes cut into pieces, import back to the known parts, labels and sides."""

import json

import numpy as np
import pytest

from sdm_core.categories import get_category
from sdm_core.cli.main import main
from sdm_core.datasets import make_shape
from sdm_core.exceptions import InvalidInputError
from sdm_core.io.meshes import load_shape
from sdm_core.io.partnet import _TURN, import_partnet, read_partnet_shape

# where each procedural label sits in a PartNet tree: (inner node names..., leaf name)
CHAIR_NODES = {"seat": ("chair_seat", "seat_surface"), "back": ("chair_back", "back_surface", "back_single_surface"),
               "arm_left": ("chair_arm", "arm_holistic_frame"), "arm_right": ("chair_arm", "arm_holistic_frame"),
               "base": ("chair_base", "pedestal_base", "central_support"), "stretcher": ("chair_base", "regular_leg_base",
                                                                                       "bar_stretcher")}
TABLE_NODES = {"top": ("tabletop", "tabletop_surface"), "leg_center": ("table_base", "pedestal_base", "central_support"),
               "foot": ("table_base", "pedestal_base", "pedestal"), "stretcher": ("table_base", "regular_leg_base",
                                                                                 "bar_stretcher")}


def nodes_of(category, label):
    table = CHAIR_NODES if category == "chair" else TABLE_NODES
    if label.startswith("leg_") and label != "leg_center":
        return ("chair_base" if category == "chair" else "table_base", "regular_leg_base", "leg")
    return table[label]


def cut(mesh):
    """Two pieces: the faces on either side of the mesh's middle along its longest axis."""
    axis = int(np.argmax(mesh.extents))
    side = mesh.triangles_center[:, axis] < mesh.bounds.mean(axis=0)[axis]
    return [mesh.submesh([np.flatnonzero(side == s)], append=True) for s in (True, False) if (side == s).any()]


def write_partnet(folder, category, seed, *, front="+z", shift=(0.3, 0.0, -0.2), extra_node=True):
    """A PartNet data_v0 shape folder of the procedural shape; returns the shape's parts (name, label, mesh)."""
    shape = make_shape(category, seed).shape
    (folder / "objs").mkdir(parents=True)
    back = np.linalg.inv(_TURN[front])  # stored facing `front`: the import turns it to +z again
    root = {"id": 0, "name": category, "text": category.title(), "children": []}
    next_id, stem = [1], [0]

    def node(parent, name):
        for child in parent["children"]:
            if child["name"] == name and "objs" not in child and name not in ("leg", "chair_arm", "bar_stretcher"):
                return child
        child = {"id": next_id[0], "name": name, "text": name, "children": []}
        next_id[0] += 1
        parent["children"].append(child)
        return child

    def pieces(parent, name, mesh):
        leaf = node(parent, name)
        leaf.pop("children")
        leaf["objs"] = []
        for piece in cut(mesh):
            piece = piece.copy()
            piece.vertices = (np.asarray(piece.vertices) + shift) @ back.T
            piece.export(folder / "objs" / f"original-{stem[0]}.obj")
            leaf["objs"].append(f"original-{stem[0]}")
            stem[0] += 1

    for part in shape.parts:
        path = nodes_of(category, part.label)
        parent = root
        for name in path[:-1]:
            parent = node(parent, name) if name not in ("chair_arm",) else _fresh(parent, name, next_id)
        pieces(parent, path[-1], part.mesh)
    if extra_node:  # a node no rule maps
        import trimesh

        pieces(node(root, f"{category}_head"), "headrest", trimesh.creation.box(extents=[0.1, 0.1, 0.1]))
    (folder / "result_after_merging.json").write_text(json.dumps([root]))
    (folder / "meta.json").write_text(json.dumps({"model_cat": category.title(), "anno_id": folder.name}))
    return [(p.name, p.label, p.mesh) for p in shape.parts]


def _fresh(parent, name, next_id):
    child = {"id": next_id[0], "name": name, "text": name, "children": []}
    next_id[0] += 1
    parent["children"].append(child)
    return child


def expected_boxes(parts):
    lo = np.min([m.bounds[0] for _, _, m in parts], axis=0)
    hi = np.max([m.bounds[1] for _, _, m in parts], axis=0)
    offset = np.array([(lo[0] + hi[0]) / 2, lo[1], (lo[2] + hi[2]) / 2])
    return {name: (m.bounds - offset) for name, _, m in parts}


@pytest.mark.parametrize("category, seed, front", [("chair", 4, "+z"), ("chair", 1, "-z"), ("chair", 0, "+x"),
                                                   ("table", 1, "-x"), ("table", 3, "+z")])
def test_partnet_fixtures_import_to_the_known_parts_labels_and_sides(tmp_path, category, seed, front):
    known = write_partnet(tmp_path / "data_v0" / "1001", category, seed, front=front)
    spec = get_category(category)
    # chairs find their front by the back behind the seat; tables are told
    parts, info = read_partnet_shape(tmp_path / "data_v0" / "1001", spec, front="auto" if category == "chair" else front)
    assert info["front"] == front
    assert info["unmapped"] == [f"{category}/{category}_head/headrest (2 pieces)"]
    assert sorted(n for n, _, _ in parts) == sorted(n for n, _, _ in known)  # labels, sides, stretcher numbers
    want = expected_boxes(known)
    labels = {n: lab for n, lab, _ in known}
    for label in set(labels.values()):  # per label, the same boxes (parts of a label are numbered by place)
        got = sorted(np.round(m.bounds, 9).ravel().tolist() for _, lab, m in parts if lab == label)
        expect = sorted(np.round(b, 9).ravel().tolist() for n, b in want.items() if labels[n] == label)
        assert np.allclose(got, expect, atol=1e-8), label


def test_import_writes_part_folders_that_analyze_reads_and_a_report(tmp_path):
    data = tmp_path / "data_v0"
    write_partnet(data / "2001", "chair", 4)
    write_partnet(data / "2002", "chair", 1, front="-z")
    (data / "2003").mkdir()  # no tree
    (data / "2003" / "result_after_merging.json").write_text("[{\"name\": \"chair\", \"children\": 3}]")
    write_partnet(data / "2004", "chair", 0)
    (data / "2004" / "objs" / "original-0.obj").unlink()  # a missing piece
    out = tmp_path / "shapes"
    assert main(["import", "partnet", str(data), "-o", str(out), "--category", "chair", "--quiet", "--workers", "2"]) == 0
    report = json.loads((out / "import_report.json").read_text())
    status = {s["id"]: (s["status"], s["reason"]) for s in report["shapes"]}
    assert status["2001"] == ("ok", None) and status["2002"] == ("ok", None)
    assert status["2003"] == ("failed", "MeshError: 2003/result_after_merging.json: `root.children` and "
                                        "`root.objs` must be lists")
    assert status["2004"] == ("failed", "MeshError: 2004: 1 piece(s) the tree names are missing from objs/: original-0")
    assert sorted(p.name for p in out.iterdir()) == ["2001", "2002", "import_report.json"]  # nothing half-written
    shape = load_shape(out / "2002", category="chair")
    assert sorted(p.name for p in shape.parts) == sorted(n for n, _, _ in write_partnet(tmp_path / "again", "chair", 1))
    assert main(["analyze", str(out / "2001"), "--category", "chair", "-o", str(tmp_path / "a.json")]) == 0
    record = json.loads((out / "2001" / "partnet.json").read_text())
    assert record["anno_id"] == "2001" and record["nodes"]["stretcher_0"]["path"] == "chair/chair_base/regular_leg_base/bar_stretcher"
    # a re-run takes the imported shapes as they are
    again = import_partnet(data, out, "chair", progress=False)
    assert sorted(again.cached) == ["2001", "2002"] and not again.done


def test_unknown_labels_bad_options_and_hostile_names_are_refused(tmp_path):
    data = tmp_path / "data_v0"
    write_partnet(data / "3001", "table", 1)
    with pytest.raises(InvalidInputError, match=r"no PartNet label map for category 'mug': give a map file \(--map\)"):
        import_partnet(data, tmp_path / "out", "mug", progress=False)
    with pytest.raises(InvalidInputError, match=r"--unmapped keep labels unmapped pieces 'other', which category 'table'"):
        import_partnet(data, tmp_path / "out", "table", unmapped="keep", progress=False)
    with pytest.raises(InvalidInputError, match=r"`ids\[0\]` must be a name that is safe as a file name"):
        import_partnet(data, tmp_path / "out", "table", ids=["../../etc"], progress=False)
    # a map that gives a label the category lacks: that shape fails with the reason, nothing is written
    bad = {"table": [{"node": "tabletop", "label": "slab"}, {"node": "leg", "label": "leg_{fb}_{lr}"}]}
    report = import_partnet(data, tmp_path / "out", "table", map_doc=bad, progress=False)
    assert report.failed == {"3001": "MeshError: 3001: the map gives 'table/tabletop' the label 'slab', which "
                                     "category 'table' does not have; fix the map (or the category file)"}
    assert not (tmp_path / "out" / "3001").exists()
    # a piece name that leads out of the folder
    tree = json.loads((data / "3001" / "result_after_merging.json").read_text())
    tree[0]["children"][0]["children"][0]["objs"] = ["../../../outside"]
    (data / "3001" / "result_after_merging.json").write_text(json.dumps(tree))
    report = import_partnet(data, tmp_path / "out2", "table", progress=False)
    assert "must be a name that is safe as a file name" in report.failed["3001"]


def test_import_on_executors_a_lost_task_retried_once_and_an_existing_dask_scheduler(tmp_path, capsys):
    from tests.deps import need
    from tests.executors import Lossy

    data = tmp_path / "data_v0"
    write_partnet(data / "3001", "chair", 4)
    (data / "3002").mkdir()  # a broken shape: reported by name, the others imported
    (data / "3002" / "result_after_merging.json").write_text("[{\"name\": \"chair\", \"children\": 3}]")

    with Lossy(1) as pool:
        report = import_partnet(data, tmp_path / "a", "chair", ids=["3001"], executor=pool, progress=False)
    assert report.done == ["3001"] and pool.calls == 2
    with Lossy(10) as pool:
        report = import_partnet(data, tmp_path / "b", "chair", ids=["3001"], executor=pool, progress=False)
    assert report.failed == {"3001": "worker failed: its task failed twice (RuntimeError: worker lost)"}
    distributed = need("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster:
        assert main(["import", "partnet", str(data), "-o", str(tmp_path / "c"), "--category", "chair", "--quiet",
                     "--scheduler", cluster.scheduler_address]) == 0
    report = json.loads((tmp_path / "c" / "import_report.json").read_text())
    assert [(s["id"], s["status"]) for s in report["shapes"]] == [("3001", "ok"), ("3002", "failed")]
    assert report["shapes"][1]["reason"].startswith("MeshError: 3002/result_after_merging.json")
    assert sorted(p.name for p in (tmp_path / "c" / "3001").iterdir()) == \
        sorted(p.name for p in (tmp_path / "a" / "3001").iterdir())
