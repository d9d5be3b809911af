"""Valid structures: the rules as data, the check, and decoding that is valid by construction (checked
against brute force and against the check itself on random decoder outputs)."""

import itertools

import networkx as nx
import numpy as np
import pytest

from sdm_core.categories import category_from_dict, get_category
from sdm_core.datasets import make_chair_layout, make_shape
from sdm_core.exceptions import CategoryError, LayoutError
from sdm_core.structures import GROUND
from sdm_core.support import decode_layout, encode_layout
from sdm_core.support.validity import _allowed, structure_violations, valid_existence

SMALL = category_from_dict({
    "format": "sdm-category", "version": 1, "name": "stool", "labels": ["seat", "leg_left", "leg_right", "post", "rung", "cushion"],
    "partners": {"leg_left": "leg_right"}, "max_count": {"rung": 2},
    "rules": {"exclusive": [["leg_left", "leg_right", "rung"], ["post"]], "required": ["seat"]},
    "support": [{"supporter": "ground", "supported": "leg_left", "kind": "below"},
                {"supporter": "ground", "supported": "leg_right", "kind": "below"},
                {"supporter": "ground", "supported": "post", "kind": "below"},
                {"supporter": "leg_left", "supported": "seat", "kind": "below"},
                {"supporter": "leg_right", "supported": "seat", "kind": "below"},
                {"supporter": "post", "supported": "seat", "kind": "below"},
                {"supporter": "leg_left", "supported": "rung", "kind": "side"},
                {"supporter": "leg_right", "supported": "rung", "kind": "side"},
                {"supporter": "rung", "supported": "rung", "kind": "side"},
                {"supporter": "seat", "supported": "cushion", "kind": "below"}]})


def brute_force_existence(p, spec):
    """The most probable mask allowed by the rules, by enumerating every mask."""
    labels = [label for label, _ in spec.slots]
    holds, grounded = _allowed(spec)
    best, best_value = None, -np.inf
    for mask in itertools.product((False, True), repeat=spec.n_slots):
        on = {labels[s] for s in range(spec.n_slots) if mask[s]}
        if any(mask[s] and k > 0 and not mask[s - 1] for s, (_, k) in enumerate(spec.slots)):
            continue
        if any((a in on) != (b in on) for a, b in spec.partners.items()):
            continue
        if sum(bool(set(g) & on) for g in spec.rules.get("exclusive", ())) > 1:
            continue
        if any(label not in on for label in spec.rules.get("required", ())):
            continue
        g = nx.DiGraph()
        g.add_node(-1)
        present = [s for s in range(spec.n_slots) if mask[s]]
        g.add_edges_from((-1, s) for s in present if grounded(labels[s]))
        g.add_edges_from((t, s) for t in present for s in present if t != s and holds(labels[t], labels[s]))
        if len(nx.descendants(g, -1)) != len(present):
            continue
        value = sum(np.log(p[s]) if mask[s] else np.log1p(-p[s]) for s in range(spec.n_slots))
        if value > best_value:
            best, best_value = np.array(mask), value
    return best, best_value


@pytest.mark.parametrize("seed", range(30))
def test_the_most_probable_valid_existence_matches_brute_force(seed):
    p = np.random.default_rng(seed).uniform(0.02, 0.98, SMALL.n_slots)
    want, value = brute_force_existence(p, SMALL)
    got = valid_existence(p, SMALL)
    got_value = sum(np.log(p[s]) if got[s] else np.log1p(-p[s]) for s in range(SMALL.n_slots))
    assert got_value == pytest.approx(value, abs=1e-9)
    assert got.tolist() == want.tolist() or got_value == pytest.approx(value, abs=1e-9)


def test_legs_and_a_swivel_base_never_come_together():
    spec = get_category("chair")
    array = encode_layout(make_chair_layout(0, base="legs", arms=False, stretchers="none"), spec)
    base = spec.slots.index(("base", 0))
    array[base, 0] = 0.8  # the decoder also says "base", but less surely than the four legs (1.0)
    layout = decode_layout(array, spec, half_sizes=np.ones((spec.n_slots, 3)) * 0.1)
    labels = {p.label for p in layout.parts}
    assert "base" not in labels and {"leg_front_left", "leg_back_right"} <= labels
    assert structure_violations(layout, spec) == []


@pytest.mark.parametrize("category", ["chair", "table", "airplane", "car"])
def test_random_decoder_outputs_decode_to_valid_structures(category):
    spec = get_category(category)
    n = spec.n_slots
    rng = np.random.default_rng(7)
    for k in range(20):
        # a decoder's soft output near an encoded procedural shape, plus noise everywhere
        base = encode_layout(make_shape(category, k).layout, spec)
        array = np.clip(0.7 * base + rng.uniform(0.0, 0.45, base.shape), 0.0, 1.0)
        array[:, 2 * n + 1:2 * n + 4] = base[:, 2 * n + 1:2 * n + 4]
        layout = decode_layout(array, spec, half_sizes=np.ones((n, 3)) * 0.05)
        assert structure_violations(layout, spec) == [], (category, k)
        # thresholding on its own is what the rules catch
    noisy = np.clip(rng.uniform(0.3, 0.7, base.shape), 0, 1)
    loose = decode_layout(noisy, spec, half_sizes=np.ones((n, 3)) * 0.05, valid=False)
    assert structure_violations(loose, spec)


def test_partners_are_held_alike_and_every_part_reaches_the_ground():
    spec = get_category("table")
    layout = make_shape("table", 1).layout  # four legs and four stretchers
    array = encode_layout(layout, spec).astype(float) * 0.8 + 0.1
    n = spec.n_slots
    legs = {label: spec.slots.index((label, 0)) for label in ("leg_front_left", "leg_front_right")}
    stretchers = [spec.slots.index(("stretcher", k)) for k in range(4)]
    for s in stretchers:  # the decoder is unsure who holds the stretchers: lower every hold of them
        array[:, 1 + s] *= 0.4
        array[s, n + 1:2 * n + 1] *= 0.4
    decoded = decode_layout(array, spec, half_sizes=np.ones((n, 3)) * 0.05)
    assert structure_violations(decoded, spec) == []
    held = {e.supported for e in decoded.support}
    assert {p.name for p in decoded.parts} <= held  # every part is held (stretchers too)
    assert legs and all(e.supporter != GROUND or e.supported.startswith("leg") for e in decoded.support)


def test_structure_violations_name_what_is_wrong():
    spec = get_category("chair")
    layout = make_chair_layout(0, base="legs", arms=True, stretchers="none")
    assert structure_violations(layout, spec) == []
    no_arm = layout.replace(parts=[p for p in layout.parts if p.name != "arm_right"],
                            support=[e for e in layout.support if "arm_right" not in (e.supporter, e.supported)],
                            symmetry=[s for s in layout.symmetry if "arm_right" not in s.parts])
    assert structure_violations(no_arm, spec) == ["'arm_left' without its partner 'arm_right'"]
    floating = layout.replace(support=[e for e in layout.support if e.supported != "back"])
    assert "'back' does not reach the ground" in structure_violations(floating, spec)


def test_rules_are_checked_in_the_category_document():
    doc = {"format": "sdm-category", "version": 1, "name": "c", "labels": ["a", "b"]}
    with pytest.raises(CategoryError, match=r"`rules` has unknown keys \['forbid'\]"):
        category_from_dict({**doc, "rules": {"forbid": []}})
    with pytest.raises(CategoryError, match=r"`rules.exclusive\[1\]` names unknown label 'z'"):
        category_from_dict({**doc, "rules": {"exclusive": [["a"], ["z"]]}})
    with pytest.raises(CategoryError, match=r"`rules.together` must be a list of non-empty label lists"):
        category_from_dict({**doc, "rules": {"together": ["a"]}})
    contradiction = category_from_dict({**doc, "rules": {"exclusive": [["a"], ["b"]], "required": ["a", "b"]}})
    with pytest.raises(LayoutError, match=r"category 'c': no set of parts satisfies its rules"):
        valid_existence(np.full(2, 0.5), contradiction)
