"""Fuzzing (hypothesis): the readers and the commands answer every bad input with a result or a clean
error (an SdmError, exit 1), never another exception, and never write outside the output folder.
``benchmarks/fuzz.py`` runs the same cases 10,000 at a time."""

from __future__ import annotations

import copy
import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sdm_core.exceptions import SdmError
from tests.fuzzing import KINDS, Case, _slots, fixtures, layout_documents, run_api, run_cli

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10 ** 25, 10 ** 25) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12) | st.sampled_from(["ground", "below", "side", "x", "y", "../../X", "seat", "a\x00"]),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12)


@pytest.fixture(scope="module")
def docs():
    return layout_documents()


@pytest.fixture(scope="module")
def structurenet():
    from tests.fuzzing import DATA

    return json.loads(DATA.read_text())


def _implant(doc, data):
    """`doc` with one value anywhere replaced by a drawn JSON value (or the key dropped)."""
    doc = copy.deepcopy(doc)
    slots = list(_slots(doc))
    container, key = slots[data.draw(st.integers(0, len(slots) - 1), label="where")]
    if isinstance(container, dict) and data.draw(st.booleans(), label="drop"):
        del container[key]
    else:
        container[key] = data.draw(json_values, label="value")
    return doc


@SETTINGS
@given(data=st.data())
def test_the_layout_reader_and_refine_answer_every_document(docs, data):
    from sdm_core.io import layout_from_dict, layout_from_json
    from sdm_core.refine import refine

    doc = _implant(docs[data.draw(st.integers(0, len(docs) - 1), label="doc")], data)
    try:
        layout = layout_from_dict(doc)
    except SdmError:
        return
    result = refine(layout, time_limit=5.0)
    assert result.status.value in ("optimal", "infeasible", "time_limit", "error")
    text = json.dumps(doc, allow_nan=True)
    try:
        layout_from_json(text)
    except SdmError:
        pass


@SETTINGS
@given(data=st.data())
def test_structurenet_import_answers_every_tree(structurenet, data):
    from sdm_core.io import import_structurenet

    doc = _implant(structurenet, data)
    for category in (None, "chair"):
        try:
            import_structurenet(doc, category=category)
        except SdmError:
            pass


@SETTINGS
@given(manifest=json_values, data=st.data())
def test_parts_json_and_part_names_answer_every_manifest(tmp_path, manifest, data):
    from sdm_core.io.meshes import load_part_folder
    from tests.fuzzing import TETRA

    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    (folder / "seat.obj").write_text(TETRA)
    if data.draw(st.booleans(), label="wrap"):
        manifest = {"parts": [manifest] if not isinstance(manifest, list) else manifest}
    (folder / "parts.json").write_text(json.dumps(manifest, allow_nan=True))
    try:
        load_part_folder(folder)
    except SdmError:
        pass


@SETTINGS
@given(lines=st.lists(st.sampled_from(["v 0 0 0", "v 1 0 0", "v 0 1 0", "v 0 0 1", "v 1e308 0 0", "v x 0 0",
                                       "v 0 0", "f 1 2 3", "f 1 3 4", "f 0 1 2", "f 1 2 99", "f -1 -2 -3",
                                       "f 1 2", "f a b c", "g seat", "g ../../X", "g leg\u202e", "o part",
                                       "g ", "# comment", "vt 0 0", "f 1/1/1 2/2/2 3/3/3"]), max_size=20))
def test_the_labeled_obj_parser_answers_every_file(tmp_path, lines):
    from sdm_core.io.meshes import load_labeled_mesh

    path = Path(tempfile.mkdtemp(dir=tmp_path)) / "shape.obj"
    path.write_text("\n".join(lines) + "\n")
    try:
        load_labeled_mesh(path)
    except SdmError:
        pass


@pytest.fixture(scope="module")
def case_fixtures(tmp_path_factory):
    return fixtures(tmp_path_factory.mktemp("fuzz"))


@pytest.mark.parametrize("kind", KINDS)
def test_generated_cases_through_the_api_and_the_commands(tmp_path, case_fixtures, kind):
    """The cases of benchmarks/fuzz.py (seeded mutations of real inputs, edit scripts included)."""
    for seed in range(12):
        case = Case(kind, seed, tmp_path / f"{kind}-{seed}", case_fixtures)
        for outcome in [run_api(case)] + run_cli(case):
            assert outcome.ok, (kind, seed, outcome.via, outcome.error)
            assert outcome.outside == [], (kind, seed, outcome.via, outcome.outside)
