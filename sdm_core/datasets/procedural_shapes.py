"""Procedural shape collections: labeled part meshes with their ground-truth relations, for 7 categories.

A shape is built from a clean procedural box layout (:mod:`.procedural_layouts`,
:mod:`.procedural_objects`): every part gets a mesh of its own connectivity whose bounding box is exactly
the part's box, in a style drawn per shape (turned, tapered, square or round legs; flat, curved, arched or
ladder backs; bevelled, rounded or oval tops; swept and tapered wings; ...), so the layout's support,
symmetry and equal-length relations are the shape's truth. Symmetric partners share their style and are
mirror images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._extras import require
from .._validation import check_in
from ..exceptions import InvalidInputError
from ..structures import Layout, Shape
from . import _primitives as P
from .procedural_layouts import make_chair_layout, make_table_layout
from .procedural_objects import OBJECT_MAKERS

__all__ = ["CATEGORIES", "ProceduralShape", "make_shape", "make_shapes"]

CATEGORIES = ("chair", "table", "airplane", "car", "mug", "monitor", "guitar")

_STYLES = {
    "leg": ("square", "tapered", "turned", "round"),
    "back": ("panel", "curved", "arched", "ladder"),
    "arm": ("block", "post"),
    "seat": ("bevel", "cushion"),
    "top": ("bevel", "rounded", "thick_edge"),
    "base": ("star", "disc"),
    "wing": ("swept", "straight"),
    "car_body": ("sedan", "hatchback", "van"),
    "mug_body": ("straight", "tapered", "barrel"),
    "handle": ("round", "square"),
    "guitar_body": ("acoustic", "electric"),
    "screen": ("flat", "bezel"),
}


@dataclass(frozen=True, eq=False)
class ProceduralShape:
    """A generated shape: part meshes (`shape`) and its truth (`layout`: boxes and relations).

    Attributes
    ----------
    shape : Shape
        Part meshes with names and labels; each mesh's bounding box equals the layout's box.
    layout : Layout
        The ground truth: support, symmetry and (derived) equal-length relations.
    variant : dict
        Structural variant and per-shape styles (also in ``layout.extra["procedural"]``).
    """

    shape: Shape
    layout: Layout
    variant: dict

    @property
    def category(self) -> str:
        return self.layout.category


def make_shape(category: str, seed: int = 0, **options) -> ProceduralShape:
    """One procedural shape of `category` from `seed`.

    Parameters
    ----------
    category : {"chair", "table", "airplane", "car", "mug", "monitor", "guitar"}
    seed : int
        Seeds the structure (unless fixed by `options`), the proportions and the styles.
    **options
        Structural options of the category's layout maker (``base=``, ``arms=``, ``variant=``, ...).

    Examples
    --------
    >>> s = make_shape("chair", 3, base="legs", arms=True)
    >>> s.shape.part("arm_left").mesh.is_watertight, s.layout.part("seat").label
    (True, 'seat')
    """
    check_in(category, "category", options=CATEGORIES)
    if category == "chair":
        layout = make_chair_layout(seed, **options)
    elif category == "table":
        layout = make_table_layout(seed, **options)
    else:
        layout = OBJECT_MAKERS[category](seed, **options)
    rng = np.random.default_rng([seed, 7919])
    styles = {k: str(v[rng.integers(len(v))]) for k, v in _STYLES.items()}
    meshes = []
    for part in layout.parts:
        maker = _MESHERS[(category, part.label)] if (category, part.label) in _MESHERS else _MESHERS[part.label]
        mesh = maker(np.random.default_rng([seed, _stable_hash(part.name)]), part, styles, layout)
        mesh = P.fit_box(mesh, part.center, part.half_size)
        meshes.append((part.name, part.label, mesh))
    variant = dict(layout.extra.get("procedural", {}))
    used = sorted({_style_key(category, p.label) for p in layout.parts} - {None})
    variant["styles"] = {k: styles[k] for k in used}
    layout = layout.replace(extra={**layout.extra, "procedural": variant})
    return ProceduralShape(Shape.from_meshes(meshes, category=category), layout, variant)


def make_shapes(category: str, n: int, seed: int = 0, **options) -> list[ProceduralShape]:
    """`n` shapes of `category` from seeds ``seed, seed + 1, ...``."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise InvalidInputError(f"`n` must be an integer >= 0; got {n!r}")
    return [make_shape(category, seed + k, **options) for k in range(n)]


def _stable_hash(text: str) -> int:
    return int.from_bytes(text.encode("utf-8")[:16].ljust(16, b"\0"), "little") % (2 ** 31)


def _style_key(category: str, label: str):
    if label.startswith("leg_") and label != "leg_center":
        return "leg"
    if label.startswith("arm_"):
        return "arm"
    if label.startswith(("wing_", "stabilizer_")):
        return "wing"
    if category == "chair" and label in ("seat", "back", "base"):
        return label
    if category == "table" and label == "top":
        return "top"
    return {("car", "body"): "car_body", ("mug", "body"): "mug_body", ("mug", "handle"): "handle",
            ("guitar", "body"): "guitar_body", ("monitor", "screen"): "screen"}.get((category, label))


def _long_axis(part) -> str:
    return "xyz"[int(np.argmax(part.half_size))]


def _mirror_x(mesh):
    mesh.vertices = mesh.vertices * [-1.0, 1.0, 1.0]
    mesh.invert()
    return mesh


# ---------------------------------------------------------------------------------------------- chairs/tables

def _leg(rng, part, styles, layout):
    style = styles["leg"]
    y = np.linspace(0.0, 1.0, 24)
    if style == "turned":
        r = 1.0 - 0.25 * y + 0.25 * np.exp(-((y - 0.7) / 0.06) ** 2) + 0.2 * np.exp(-((y - 0.25) / 0.05) ** 2)
        r[-3:] = 1.2  # the square-ish block under the seat
        return P.revolve(r, y, 24)
    if style == "round":
        return P.revolve(1.0 - 0.15 * (1 - y), y, 24)
    taper = 0.6 if style == "tapered" else 1.0
    heights = [0.0, 0.02, 0.98, 1.0]
    scales = [taper * 0.9, taper, 1.0, 0.9]
    base = P.rounded_rect(1.0, 1.0, 0.15)
    return P.loft([base * s for s in scales], heights)


def _bar(rng, part, styles, layout):
    axis = _long_axis(part)
    if styles["leg"] in ("turned", "round"):
        t = np.linspace(0, 1, 12)
        return P.revolve(1.0 - 0.2 * np.sin(np.pi * t), t, 16, axis=axis)  # slightly waisted
    return P.loft([P.rounded_rect(1.0, 1.0, 0.2)] * 2, [0.0, 1.0], axis=axis)


def _slab(rng, part, styles, layout, style=None):
    style = style or styles.get("seat", "bevel")
    a, b = part.half_size[0], part.half_size[2]
    r = 0.12 * min(a, b)
    if style == "cushion":
        prof = P.superellipse(a, b, 5.0)
        heights = [0.0, 0.15, 0.5, 0.85, 1.0]
        scales = [0.9, 0.97, 1.0, 0.97, 0.88]
    else:
        prof = P.rounded_rect(a, b, r)
        heights, scales = [0.0, 0.2, 0.8, 1.0], [0.94, 1.0, 1.0, 0.94]
    return P.loft([prof * s for s in scales], heights)


def _top(rng, part, styles, layout):
    style = styles["top"]
    a, b = part.half_size[0], part.half_size[2]
    round_top = style == "rounded" and not any(p.label.startswith("leg_front") for p in layout.parts)
    if round_top:  # an oval top only where no corner legs must reach it
        prof = P.superellipse(a, b, 2.2, 64)
    else:
        prof = P.rounded_rect(a, b, min(0.06, 0.2 * min(a, b)) if style != "bevel" else 0.01)
    if style == "thick_edge":
        return P.loft([prof * s for s in (0.97, 1.0, 1.0, 0.98)], [0.0, 0.1, 0.9, 1.0])
    return P.loft([prof * s for s in (0.985, 1.0, 1.0, 0.97)], [0.0, 0.3, 0.7, 1.0])


def _back(rng, part, styles, layout):
    style = styles["back"]
    a, h = part.half_size[0], part.half_size[1]
    if style == "ladder":
        post = 0.12
        meshes = []
        for sx in (-1, 1):
            m = P.loft([P.rounded_rect(post, 1.0, 0.02)] * 2, [0.0, 2.0])
            m.apply_translation([sx * (1 - post), -1.0, 0])
            meshes.append(m)
        for k, y in enumerate(np.linspace(-0.3, 0.85, 3)):
            m = P.loft([P.rounded_rect(1.0 - post, 0.09 if k < 2 else 0.14, 0.02)] * 2, [-0.45, 0.45], axis="z")
            m.apply_translation([0, y, 0])
            meshes.append(m)
        return P.union(meshes)
    if style == "arched":  # a round top half over a square bottom half
        theta = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        c, s = np.cos(theta), np.sin(theta)
        up = s > 0
        x = a * np.sign(c) * np.abs(c) ** np.where(up, 2 / 2.6, 2 / 12)
        y = h * np.sign(s) * np.abs(s) ** np.where(up, 2 / 2.6, 2 / 12)
        prof = np.stack([x, -y], 1)  # axis z maps (u, v) to (x, -y)
    else:
        prof = P.rounded_rect(a, h, 0.08 * min(a, h))
        prof = prof * [1.0, -1.0]
    mesh = P.loft([prof, prof], [-1.0, 1.0], axis="z")
    if style == "curved":
        mesh = P.bend(mesh, along="x", toward="z", depth=-2.5)
    return mesh


def _arm(rng, part, styles, layout):
    if styles["arm"] == "post":
        pad = P.loft([P.rounded_rect(1.0, 0.18, 0.08)] * 2, [-1.0, 1.0], axis="z")
        pad.apply_translation([0, 0.82, 0])
        post = P.loft([P.rounded_rect(0.45, 0.3, 0.1)] * 2, [-1.0, 0.7])
        post.apply_translation([0, 0, 0.6])
        return P.union([pad, post])
    prof = P.rounded_rect(1.0, 1.0, 0.45) * [1.0, -1.0]
    return P.loft([prof * s for s in (0.9, 1.0, 1.0, 0.9)], [-1.0, -0.9, 0.9, 1.0], axis="z")


def _swivel_base(rng, part, styles, layout):
    column = P.revolve([0.12, 0.12, 0.09, 0.09, 0.2], [0.15, 0.2, 0.3, 0.95, 1.0], 24)
    if styles["base"] == "disc":
        foot = P.revolve([0.95, 1.0, 1.0, 0.6], [0.0, 0.03, 0.12, 0.2], 40)
    else:
        spokes = 5
        star = P.polar(lambda t: 0.25 + 0.75 * np.abs(np.cos(spokes * t / 2)) ** 8, 80)
        foot = P.loft([star * 0.98, star, star * 0.8], [0.0, 0.08, 0.18])
    return P.union([foot, column])


def _column(rng, part, styles, layout):
    y = np.linspace(0, 1, 20)
    r = 0.7 + 0.3 * np.exp(-((y - 0.15) / 0.1) ** 2) + 0.15 * np.exp(-((y - 0.85) / 0.05) ** 2)
    return P.revolve(r, y, 32)


def _foot(rng, part, styles, layout):
    if styles["base"] == "star":
        star = P.polar(lambda t: 0.3 + 0.7 * np.abs(np.cos(2 * t)) ** 6, 64)
        return P.loft([star * 0.95, star, star * 0.7], [0.0, 0.5, 1.0])
    return P.revolve([0.95, 1.0, 1.0, 0.5], [0.0, 0.2, 0.6, 1.0], 48)


# ---------------------------------------------------------------------------------------------- airplanes

def _fuselage(rng, part, styles, layout):
    z = np.linspace(0.0, 1.0, 30)  # tail at 0, nose at 1 (+z)
    nose = np.clip((1.0 - z) / 0.12, 0, 1) ** 0.5
    # full width where the stabilizers and the fin sit (they reach into it), a short cone behind them
    tail = 1.0 - 0.5 * np.clip((0.08 - z) / 0.08, 0, 1) ** 1.5
    return P.revolve(np.maximum(nose * tail, 0.05), z, 32, axis="z")


def _wing(rng, part, styles, layout):
    """Tapered wing along x from root (x=0) to tip (x=1), airfoil in (y, z); built right, mirrored left."""
    swept = styles["wing"] == "swept"
    span = np.linspace(0.0, 1.0, 8)
    profiles, heights = [], []
    for s in span:
        chord = 1.0 - 0.55 * s
        theta = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        zc = chord * np.cos(theta) - (0.6 * s if swept else 0.0)
        yc = 0.12 * chord * np.sin(theta) * (1 + 0.3 * np.cos(theta))
        profiles.append(np.stack([-yc, zc], 1))  # axis x maps (u, v) to (y, z) = (-u, v)
        heights.append(s)
    mesh = P.loft(profiles, heights, axis="x")
    return _mirror_x(mesh) if part.center[0] < 0 else mesh


def _fin(rng, part, styles, layout):
    """A vertical fin (or winglet): thin in x, swept back along z as it rises."""
    theta = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    profiles, heights = [], []
    for s in np.linspace(0.0, 1.0, 6):
        chord = 1.0 - 0.6 * s
        profiles.append(np.stack([0.1 * chord * np.sin(theta), chord * np.cos(theta) - 0.5 * s], 1))
        heights.append(s)
    return P.loft(profiles, heights)


def _nacelle(rng, part, styles, layout):
    z = np.linspace(0.0, 1.0, 16)
    return P.revolve(0.75 + 0.25 * np.sin(np.pi * np.clip(z * 1.2, 0, 1)), z, 24, axis="z")


def _gear(rng, part, styles, layout):
    strut = P.loft([P.polar(0.25, 12)] * 2, [0.3, 1.0])
    wheel = P.revolve([0.8, 1.0, 1.0, 0.8], [-0.5, -0.3, 0.3, 0.5], 20, axis="x")
    wheel.apply_scale([1.0, 0.3, 0.3])
    wheel.apply_translation([0, 0.3, 0])
    return P.union([strut, wheel])


def _propeller(rng, part, styles, layout):
    hub = P.revolve([0.1, 0.15, 0.15, 0.05], [0.0, 0.2, 0.6, 1.0], 16, axis="z")
    blades = []
    for angle in (0.0, np.pi / 2):
        blade = P.loft([P.ellipse(0.08, 0.3, 12)] * 2, [-1.0, 1.0], axis="x")
        c, s = np.cos(angle), np.sin(angle)
        blade.vertices = blade.vertices @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]).T
        blade.apply_translation([0, 0, 0.4])
        blades.append(blade)
    return P.union([hub] + blades)


# ---------------------------------------------------------------------------------------------- cars

def _car_body(rng, part, styles, layout):
    if layout.extra.get("procedural", {}).get("variant") == "merged":  # the wheels belong to the body
        styled = dict(styles, car_body="sedan" if styles["car_body"] == "van" else styles["car_body"])
        shell = _car_body(rng, part, dict(styled), layout.replace(extra={}))
        shell.apply_scale([1.0, 0.75, 1.0])  # y in [0, 0.75], its floor at the axles
        shell.apply_translation([0, -1.0 + 0.28, 0])
        wheels = []
        for sx in (-0.8, 0.8):
            for sz in (-0.65, 0.65):
                w = _wheel(rng, part, styles, layout)
                w.apply_scale([0.2, 0.28, 0.28 * part.half_size[1] / part.half_size[2]])
                w.apply_translation([sx, -1.0 + 0.28, sz])
                wheels.append(w)
        return P.union([shell] + wheels)
    style = styles["car_body"]
    z = np.linspace(-1.0, 1.0, 21)
    if style == "van":
        height = 0.95 - 0.25 * np.clip((z - 0.6) / 0.4, 0, 1) ** 2
    else:
        cabin = (-0.45, 0.35) if style == "sedan" else (-0.85, 0.3)
        inside = (z > cabin[0]) & (z < cabin[1])
        height = np.where(inside, 1.0, 0.55) - 0.1 * np.clip((np.abs(z) - 0.8) / 0.2, 0, 1)
        height = np.convolve(np.pad(height, 2, mode="edge"), np.ones(5) / 5, mode="valid")
    profiles = []
    for hgt in height:
        prof = P.rounded_rect(1.0, hgt / 2, 0.25 * hgt)
        profiles.append(prof * [1.0, -1.0] + [0.0, -hgt / 2])  # bottom flat at y = 0 (v = -y)
    return P.loft(profiles, z, axis="z")


def _wheel(rng, part, styles, layout):
    return P.revolve([0.55, 0.95, 1.0, 1.0, 0.95, 0.55], [-1.0, -0.9, -0.6, 0.6, 0.9, 1.0], 32, axis="x")


def _mirror(rng, part, styles, layout):
    prof = P.superellipse(1.0, 1.0, 3.0, 24) * [1.0, -1.0]
    return P.loft([prof * 0.6, prof, prof * 0.8], [-1.0, 0.2, 1.0], axis="z")


# ---------------------------------------------------------------------------------------------- mugs, monitors, guitars

def _mug_body(rng, part, styles, layout):
    style = styles["mug_body"]
    y = np.linspace(0.0, 1.0, 14)
    outer = {"straight": np.ones_like(y), "tapered": 0.8 + 0.2 * y,
             "barrel": 0.85 + 0.15 * np.sin(np.pi * y)}[style]
    wall, floor = 0.08, 0.08
    inner = outer - wall
    radii = np.r_[outer, inner[::-1][:-1], 0.0]
    heights = np.r_[y, y[::-1][:-1] * (1 - floor) + floor, floor]
    trimesh = require("trimesh")

    profile = np.vstack([[0.0, 0.0], np.stack([radii, heights], 1)])
    cup = trimesh.creation.revolve(profile, sections=48)  # about z
    cup.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    cup.fix_normals()
    return cup


def _handle(rng, part, styles, layout):
    t = np.linspace(0.0, 1.0, 28)
    if styles["handle"] == "square":
        x = np.clip(np.sin(np.pi * t) * 1.6, 0, 1)
        y = np.cos(np.pi * t)
    else:
        x, y = np.sin(np.pi * t), np.cos(np.pi * t)
    path = np.stack([x - 0.25, y, np.zeros_like(t)], 1)  # ends reach into the body (x < 0)
    return P.tube(path, 0.14, 14)


def _screen(rng, part, styles, layout):
    a, h = part.half_size[0], part.half_size[1]
    prof = P.rounded_rect(a, h, 0.03 * min(a, h)) * [1.0, -1.0]
    if styles["screen"] == "bezel":
        return P.loft([prof * 0.9, prof, prof, prof * 0.97], [-1.0, -0.5, 0.7, 1.0], axis="z")
    return P.loft([prof * 0.97, prof, prof], [-1.0, -0.6, 1.0], axis="z")


def _stand(rng, part, styles, layout):
    return P.loft([P.rounded_rect(1.0, 1.0, 0.3) * s for s in (1.0, 0.8, 0.8, 1.0)], [0.0, 0.1, 0.9, 1.0])


def _monitor_base(rng, part, styles, layout):
    return P.loft([P.superellipse(1.0, 1.0, 3.0, 48) * s for s in (1.0, 1.0, 0.8)], [0.0, 0.5, 1.0])


def _circles_outline(circles, k: int = 72) -> np.ndarray:
    """Outline of a union of discs that contains the origin, as a polar curve (far exits of the rays)."""
    theta = np.linspace(0, 2 * np.pi, k, endpoint=False)
    d = np.stack([np.cos(theta), np.sin(theta)], 1)
    r = np.zeros(k)
    for cx, cy, rad in circles:
        b = d @ np.array([cx, cy])
        disc = b * b - (cx * cx + cy * cy - rad * rad)
        r = np.maximum(r, np.where(disc >= 0, b + np.sqrt(np.maximum(disc, 0.0)), 0.0))
    return d * r[:, None]


def _guitar_body(rng, part, styles, layout):
    if styles["guitar_body"] == "acoustic":  # a large lower bout, a waist, a smaller upper bout
        outline = _circles_outline([(0.0, -0.35, 0.65), (0.0, 0.42, 0.48)])
    else:  # a solid body with two horns, the left one shorter (a cutaway)
        outline = _circles_outline([(0.0, -0.25, 0.7), (-0.35, 0.45, 0.3), (0.3, 0.55, 0.32)])
    outline = outline * [1.0, -1.0]  # axis z maps (u, v) to (x, -y)
    return P.loft([outline * 0.97, outline, outline, outline * 0.97], [-1.0, -0.8, 0.8, 1.0], axis="z")


def _neck(rng, part, styles, layout):
    prof = P.superellipse(1.0, 1.0, 2.5, 20)
    return P.loft([prof * [1.0, 1.0], prof * [0.8, 1.0]], [0.0, 1.0])


def _head(rng, part, styles, layout):
    prof = P.rounded_rect(1.0, 1.0, 0.3)
    return P.loft([prof * [0.6, 1.0], prof, prof * [0.9, 1.0]], [0.0, 0.4, 1.0])


_MESHERS = {
    "seat": _slab, "back": _back, "arm_left": _arm, "arm_right": _arm, "stretcher": _bar,
    ("chair", "base"): _swivel_base, "top": _top, "leg_center": _column, "foot": _foot,
    "shelf": lambda rng, part, styles, layout: _slab(rng, part, styles, layout, style="bevel"),
    **{f"leg_{fb}_{lr}": _leg for fb in ("front", "back") for lr in ("left", "right")},
    "fuselage": _fuselage, "wing_left": _wing, "wing_right": _wing, "stabilizer_left": _wing,
    "stabilizer_right": _wing, "fin": _fin, "winglet_left": _fin, "winglet_right": _fin,
    "engine_left": _nacelle, "engine_right": _nacelle, "gear_front": _gear, "gear_left": _gear,
    "gear_right": _gear, "propeller": _propeller,
    ("car", "body"): _car_body, **{f"wheel_{fb}_{lr}": _wheel for fb in ("front", "back") for lr in ("left", "right")},
    "mirror_left": _mirror, "mirror_right": _mirror,
    ("mug", "body"): _mug_body, "handle": _handle,
    "screen": _screen, "stand": _stand, ("monitor", "base"): _monitor_base,
    ("guitar", "body"): _guitar_body, "neck": _neck, "head": _head,
}
