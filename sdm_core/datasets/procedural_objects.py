"""Procedural box layouts of airplanes, cars, mugs, monitors and guitars (clean, like the chair/table ones).

Each layout satisfies docs/refinement.md's constraints exactly for its `eps` (supports reach into the parts
they carry by ``1.5 eps`` of the carried half size, footprints nest, partners mirror across x = 0,
floor parts touch y = 0), so the truth relations are consistent with the boxes. Conventions as for
chairs: y up, front +z, left -x; airplanes point their nose to +z.
"""

from __future__ import annotations

import numpy as np

from .._validation import check_open_interval
from ..exceptions import InvalidInputError
from ..structures import GROUND, Layout
from .procedural_layouts import LayoutBuilder

__all__ = ["OBJECT_VARIANTS", "make_airplane_layout", "make_car_layout", "make_guitar_layout",
           "make_monitor_layout", "make_mug_layout"]

#: structural variants per category (the ``variant`` option of each maker)
OBJECT_VARIANTS = {
    "airplane": ("jet", "airliner", "propeller", "glider"),
    "car": ("mirrors", "plain", "merged"),
    "mug": ("handle", "cup"),
    "monitor": ("stand", "base_only", "panel"),
    "guitar": ("headed", "headless"),
}
#: how often each variant is drawn when not given (real collections: most mugs have handles)
_WEIGHTS = {"airplane": (0.35, 0.25, 0.25, 0.15), "car": (0.5, 0.35, 0.15), "mug": (0.8, 0.2), "monitor": (0.5, 0.25, 0.25),
            "guitar": (0.8, 0.2)}


def _pick(rng, category: str, variant):
    options = OBJECT_VARIANTS[category]
    if variant is None:
        return options[rng.choice(len(options), p=_WEIGHTS[category])]
    if variant not in options:
        raise InvalidInputError(f"`variant` must be one of {', '.join(map(repr, options))} for a {category}; "
                                f"got {variant!r}")
    return variant


def _finish(b: LayoutBuilder, category: str, order: tuple, variant: str, seed: int) -> Layout:
    b.parts.sort(key=lambda p: (order.index(p.label), p.name))
    return b.layout(category, {"variant": variant, "seed": int(seed)})


def make_airplane_layout(seed: int = 0, *, variant: str | None = None, eps: float = 0.1) -> Layout:
    """An airplane: fuselage along z, wings and stabilizers held from the side, a fin on top.

    ``variant``: ``"jet"`` (an engine under each wing, landing gear), ``"airliner"`` (two engines under
    each wing), ``"propeller"`` (a nose propeller, gear) or ``"glider"`` (long wings with winglets, resting
    on its belly).

    >>> plane = make_airplane_layout(0, variant="jet")
    >>> sorted({e.supporter for e in plane.support if e.supported == "fuselage"})
    ['gear_front', 'gear_left', 'gear_right']
    """
    rng = np.random.default_rng(seed)
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    variant = _pick(rng, "airplane", variant)
    b = LayoutBuilder(eps)
    fw, fh, fl = rng.uniform(0.08, 0.12), rng.uniform(0.08, 0.12), rng.uniform(0.8, 1.1)
    geared = variant != "glider"
    gear_h = rng.uniform(0.06, 0.1) if geared else 0.0
    fy = b.above(2 * gear_h, fh) if geared else fh
    b.add("fuselage", "fuselage", [0, fy, 0], [fw, fh, fl])
    if geared:
        gw = fw * rng.uniform(0.08, 0.15)
        gx = fw * rng.uniform(0.4, 0.7)
        for name, x, z in (("gear_front", 0.0, fl * 0.7), ("gear_left", -gx, -fl * 0.1), ("gear_right", gx, -fl * 0.1)):
            b.add(name, name, [x, gear_h, z], [gw, gear_h, gw * 2])
            b.edge(GROUND, name)
            b.edge(name, "fuselage")
        b.mirror("gear_left", "gear_right")
    else:
        b.edge(GROUND, "fuselage")
    span = rng.uniform(0.7, 1.0) * (1.5 if variant == "glider" else 1.0)
    chord = rng.uniform(0.18, 0.28) * (0.7 if variant == "glider" else 1.0)
    wing_t = fh * rng.uniform(0.12, 0.2)
    wy = fy - fh * rng.uniform(0.1, 0.5)
    wz = rng.uniform(-0.1, 0.15)
    for sign, label in ((-1, "wing_left"), (1, "wing_right")):
        b.add(label, label, [b.beside(sign * fw, span / 2, sign), wy, wz], [span / 2, wing_t, chord])
        b.edge("fuselage", label, "side", "x")
    b.mirror("wing_left", "wing_right")
    st_span, st_chord = span * rng.uniform(0.25, 0.35), chord * rng.uniform(0.45, 0.6)
    tail_z = -fl + st_chord * 1.1
    for sign, label in ((-1, "stabilizer_left"), (1, "stabilizer_right")):
        b.add(label, label, [b.beside(sign * fw, st_span / 2, sign), fy + fh * 0.3, tail_z],
              [st_span / 2, wing_t * 0.7, st_chord])
        b.edge("fuselage", label, "side", "x")
    b.mirror("stabilizer_left", "stabilizer_right")
    fin_h = rng.uniform(0.12, 0.2)
    b.add("fin", "fin", [0, b.above(fy + fh, fin_h), tail_z], [wing_t * 0.6, fin_h, st_chord * 1.1])
    b.edge("fuselage", "fin")
    if variant in ("jet", "airliner"):
        eh, el = rng.uniform(0.035, 0.05), chord * rng.uniform(0.6, 0.9)
        slots = (0.45,) if variant == "jet" else (0.3, 0.65)
        for k, at in enumerate(slots):
            suffix = "" if variant == "jet" else f"_{k}"
            for sign, side in ((-1, "left"), (1, "right")):
                wing = b.parts[[p.name for p in b.parts].index(f"wing_{side}")]
                x = wing.center[0] + sign * (at - 0.5) * 2 * wing.half_size[0] * 0.9
                name = f"engine_{side}{suffix}"
                b.add(name, f"engine_{side}", [x, b.under(wy - wing_t, eh), wz], [eh, eh, el])
                b.edge(f"wing_{side}", name, "above")
            b.mirror(f"engine_left{suffix}", f"engine_right{suffix}")
    if variant == "propeller":
        pr = min(fh * rng.uniform(1.6, 2.2), 0.95 * fy)  # clear of the floor
        pd = rng.uniform(0.015, 0.03)
        b.add("propeller", "propeller", [0, fy, b.beside(fl, pd, 1)], [pr, pr, pd])
        b.edge("fuselage", "propeller", "side", "z")
    if variant == "glider":
        lh = wing_t * rng.uniform(3, 5)
        lt = wing_t * 0.6
        for sign, side in ((-1, "left"), (1, "right")):
            wing = b.parts[[p.name for p in b.parts].index(f"wing_{side}")]
            tip = wing.center[0] + sign * wing.half_size[0]
            # as long as the wing's chord: the winglet's footprint contains the wing's on y and z
            b.add(f"winglet_{side}", f"winglet_{side}", [b.beside(tip, lt, sign), wy + lh * 0.6, wz], [lt, lh, chord])
            b.edge(f"wing_{side}", f"winglet_{side}", "side", "x")
        b.mirror("winglet_left", "winglet_right")
    order = ("fuselage", "wing_left", "wing_right", "stabilizer_left", "stabilizer_right", "fin", "engine_left",
             "engine_right", "gear_front", "gear_left", "gear_right", "winglet_left", "winglet_right", "propeller")
    return _finish(b, "airplane", order, variant, seed)


def make_car_layout(seed: int = 0, *, variant: str | None = None, eps: float = 0.1) -> Layout:
    """A car: a body resting on four wheels, optionally side mirrors held from the side; ``"merged"``: the
    wheels are part of the body's mesh (as in coarsely segmented collections) and the body stands on the
    floor.

    >>> car = make_car_layout(2, variant="mirrors")
    >>> [g.parts for g in car.equal_length_groups()][0]
    ('wheel_front_left', 'wheel_front_right', 'wheel_back_left', 'wheel_back_right')
    """
    rng = np.random.default_rng(seed)
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    variant = _pick(rng, "car", variant)
    b = LayoutBuilder(eps)
    hw, hl, hh = rng.uniform(0.8, 0.95), rng.uniform(1.9, 2.4), rng.uniform(0.55, 0.8)
    radius, tire = rng.uniform(0.3, 0.38), rng.uniform(0.1, 0.14)
    axle = hl - radius * rng.uniform(1.3, 1.8)
    if variant == "merged":
        b.add("body", "body", [0, hh + radius * 0.6, 0], [hw, hh + radius * 0.6, hl])
        b.edge(GROUND, "body")
        return _finish(b, "car", ("body",), variant, seed)
    for label, sx, sz in (("wheel_front_left", -1, 1), ("wheel_front_right", 1, 1), ("wheel_back_left", -1, -1),
                          ("wheel_back_right", 1, -1)):
        b.add(label, label, [sx * (hw - tire), radius, sz * axle], [tire, radius, radius])
        b.edge(GROUND, label)
        b.edge(label, "body")
    b.mirror("wheel_front_left", "wheel_front_right")
    b.mirror("wheel_back_left", "wheel_back_right")
    body_y = b.above(2 * radius, hh)
    b.add("body", "body", [0, body_y, 0], [hw, hh, hl])
    if variant == "mirrors":
        mx, my, mz = rng.uniform(0.06, 0.1), rng.uniform(0.04, 0.06), rng.uniform(0.04, 0.07)
        y, z = body_y + hh * rng.uniform(0.2, 0.4), hl * rng.uniform(0.15, 0.35)
        for sign, label in ((-1, "mirror_left"), (1, "mirror_right")):
            b.add(label, label, [b.beside(sign * hw, mx, sign), y, z], [mx, my, mz])
            b.edge("body", label, "side", "x")
        b.mirror("mirror_left", "mirror_right")
    order = ("body", "wheel_front_left", "wheel_front_right", "wheel_back_left", "wheel_back_right", "mirror_left",
             "mirror_right")
    return _finish(b, "car", order, variant, seed)


def make_mug_layout(seed: int = 0, *, variant: str | None = None, eps: float = 0.1) -> Layout:
    """A mug: a body on the floor and a handle held from its right side (``"cup"``: no handle)."""
    rng = np.random.default_rng(seed)
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    variant = _pick(rng, "mug", variant)
    b = LayoutBuilder(eps)
    r, h = rng.uniform(0.035, 0.05), rng.uniform(0.04, 0.065)
    b.add("body", "body", [0, h, 0], [r, h, r])
    b.edge(GROUND, "body")
    if variant == "handle":
        hx, hy, hz = rng.uniform(0.015, 0.025), h * rng.uniform(0.55, 0.8), rng.uniform(0.005, 0.008)
        b.add("handle", "handle", [b.beside(r, hx, 1), h * rng.uniform(0.95, 1.1), 0], [hx, hy, hz])
        b.edge("body", "handle", "side", "x")
    return _finish(b, "mug", ("body", "handle"), variant, seed)


def make_monitor_layout(seed: int = 0, *, variant: str | None = None, eps: float = 0.1) -> Layout:
    """A monitor: ``"stand"`` (screen on a stand on a base), ``"base_only"`` (screen on a base) or
    ``"panel"`` (a screen standing on its own foot edge)."""
    rng = np.random.default_rng(seed)
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    variant = _pick(rng, "monitor", variant)
    b = LayoutBuilder(eps)
    sw, sh, sd = rng.uniform(0.22, 0.32), rng.uniform(0.14, 0.2), rng.uniform(0.01, 0.03)
    if variant == "panel":
        b.add("screen", "screen", [0, sh, 0], [sw, sh, sd])
        b.edge(GROUND, "screen")
    else:
        # the screen's bottom band must stay clearly above the floor (not read as standing on it)
        bh = max(rng.uniform(0.006, 0.012), 1.25 * eps * sh)
        bd = rng.uniform(0.06, 0.1)
        # a screen sitting on its base directly needs the base to contain its footprint (nesting)
        bw = rng.uniform(0.08, 0.14) if variant == "stand" else sw * rng.uniform(1.0, 1.1)
        b.add("base", "base", [0, bh, 0], [bw, bh, bd])
        b.edge(GROUND, "base")
        top = 2 * bh
        if variant == "stand":
            st_w, st_h = rng.uniform(0.015, 0.03), rng.uniform(0.05, 0.09)
            st_d = min(sd * 0.8, rng.uniform(0.008, 0.015))
            b.add("stand", "stand", [0, b.above(top, st_h), 0], [st_w, st_h, st_d])
            b.edge("base", "stand")
            top = b.above(top, st_h) + st_h
            b.edge("stand", "screen")
        else:
            b.edge("base", "screen")
        b.add("screen", "screen", [0, b.above(top, sh), 0], [sw, sh, sd])
    return _finish(b, "monitor", ("screen", "stand", "base"), variant, seed)


def make_guitar_layout(seed: int = 0, *, variant: str | None = None, eps: float = 0.1) -> Layout:
    """A guitar standing upright: body on the floor, neck on the body, head on the neck
    (``"headless"``: no head)."""
    rng = np.random.default_rng(seed)
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    variant = _pick(rng, "guitar", variant)
    b = LayoutBuilder(eps)
    bw, bh, bd = rng.uniform(0.16, 0.21), rng.uniform(0.2, 0.26), rng.uniform(0.02, 0.06)
    b.add("body", "body", [0, bh, 0], [bw, bh, bd])
    b.edge(GROUND, "body")
    nw, nh, nd = rng.uniform(0.022, 0.03), rng.uniform(0.2, 0.3), rng.uniform(0.01, 0.015)
    ny = b.above(2 * bh, nh)
    b.add("neck", "neck", [0, ny, bd * 0.3], [nw, nh, nd])
    b.edge("body", "neck")
    if variant == "headed":
        hw, hh = nw * rng.uniform(1.3, 1.8), rng.uniform(0.06, 0.09)
        b.add("head", "head", [0, b.above(ny + nh, hh), bd * 0.3], [hw, hh, nd])  # contains the neck's footprint
        b.edge("neck", "head")
    return _finish(b, "guitar", ("body", "neck", "head"), variant, seed)


OBJECT_MAKERS = {"airplane": make_airplane_layout, "car": make_car_layout, "mug": make_mug_layout,
                 "monitor": make_monitor_layout, "guitar": make_guitar_layout}
