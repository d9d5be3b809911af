"""Procedural chair and table box layouts, and a `perturb` that makes them look like a decoder's output.

A clean layout satisfies every refinement constraint of docs/refinement.md exactly (for the `eps` it was
built with): each supporter reaches into the part it supports by ``1.5 * eps`` of that part's half size
(the middle of the allowed band), footprints nest, symmetric partners mirror across x = 0 with equal
sizes, legs stand on the floor at y = 0 and share their length. So refining a clean layout costs 0, and
`perturb` yields problems whose optimum is known to be small but non-zero.

Units are metres-like (a chair seat at about 0.45); y is up, the front faces +z, left is -x.
"""

from __future__ import annotations

import numpy as np

from .._validation import check_in, check_nonnegative, check_open_interval
from ..exceptions import InvalidInputError
from ..structures import GROUND, Box, Layout, Part, Support, Symmetry

__all__ = ["CHAIR_VARIANTS", "TABLE_VARIANTS", "make_chair_layout", "make_table_layout", "make_stack_layout",
           "make_bookcase_layout", "make_layout", "make_layouts", "perturb"]

CHAIR_BASES = ("legs", "swivel")
STRETCHERS = ("none", "h", "box")
CHAIR_VARIANTS = tuple((base, arms, st) for base in CHAIR_BASES for arms in (False, True)
                       for st in (STRETCHERS if base == "legs" else ("none",)))
"""(base, arms, stretchers) of every structural chair variant (8)."""

TABLE_VARIANTS = (("legs", False, "none"), ("legs", False, "h"), ("legs", False, "box"), ("legs", True, "h"),
                  ("pedestal", False, "none"), ("column", False, "none"))
"""(base, shelf, stretchers) of every structural table variant (6); a shelf rests on H stretchers, a
pedestal is a centre leg on a foot, a column a centre leg standing on the floor."""

_X_PLANE = (1.0, 0.0, 0.0, 0.0)
_LEGS = ("leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right")


class LayoutBuilder:
    """Accumulates parts and relations; `rest_on` places a part so that its support band is centred."""

    def __init__(self, eps: float):
        self.eps = eps
        self.parts: list[Part] = []
        self.support: list[Support] = []
        self.symmetry: list[Symmetry] = []

    def add(self, name, label, center, half) -> Part:
        part = Part(name, label, Box(center, half))
        self.parts.append(part)
        return part

    def above(self, top: float, half_y: float) -> float:
        """Center y of a part of half height `half_y` resting on a face at height `top`."""
        return top - 1.5 * self.eps * half_y + half_y

    def beside(self, face: float, half: float, sign: int) -> float:
        """Center (along a side axis) of a part of half size `half` held from the side by the face at
        `face`; `sign` is +1 when the part lies on the positive side of its supporter."""
        return face + sign * half * (1 - 1.5 * self.eps)

    def under(self, bottom: float, half_y: float) -> float:
        """Center y of a part of half height `half_y` hanging under a supporter whose bottom is at `bottom`."""
        return bottom + 1.5 * self.eps * half_y - half_y

    def mirror(self, a: str, b: str) -> None:
        self.symmetry.append(Symmetry((a, b), _X_PLANE))

    def edge(self, supporter, supported, kind="below", axis=None) -> None:
        self.support.append(Support(supporter, supported, kind, axis))

    def legs(self, rng, x_reach, z_reach, height, half_t, supported: str) -> tuple[float, float]:
        """Four legs standing on the floor under `supported`; returns their (x, z) offsets."""
        x, z = x_reach - half_t, z_reach - half_t
        for label, sx, sz in zip(_LEGS, (-1, 1, -1, 1), (1, 1, -1, -1)):
            self.add(label, label, [sx * x, height / 2.0, sz * z], [half_t, height / 2.0, half_t])
            self.edge(GROUND, label)
            self.edge(label, supported)
        self.mirror("leg_front_left", "leg_front_right")
        self.mirror("leg_back_left", "leg_back_right")
        return x, z

    def stretchers(self, rng, kind, x, z, half_t, height) -> list[str]:
        """Stretchers between the legs at (+-x, +-z); ``h``: two along z and a cross bar, ``box``: four."""
        if kind == "none":
            return []
        eps = self.eps
        st = half_t * rng.uniform(0.5, 0.8)  # thinner than the legs, so footprints nest
        y_side = height * rng.uniform(0.15, 0.35)
        sz = (z - half_t) / (1 - 1.5 * eps)  # reaches 1.5 eps of its half length into each leg
        names = []
        for k, (sx, front, back) in enumerate(((-1, "leg_front_left", "leg_back_left"),
                                               (1, "leg_front_right", "leg_back_right"))):
            name = f"stretcher_{k}"
            self.add(name, "stretcher", [sx * x, y_side, 0.0], [st, st, sz])
            self.edge(front, name, "side", "z")
            self.edge(back, name, "side", "z")
            names.append(name)
        self.mirror("stretcher_0", "stretcher_1")
        if kind == "h":
            ct = st * rng.uniform(0.6, 0.9)
            cx = (x - st) / (1 - 1.5 * eps)
            self.add("stretcher_2", "stretcher", [0.0, y_side, rng.uniform(-0.3, 0.3) * (sz - ct)], [cx, ct, ct])
            self.edge("stretcher_0", "stretcher_2", "side", "x")
            self.edge("stretcher_1", "stretcher_2", "side", "x")
            names.append("stretcher_2")
        else:
            sx_half = (x - half_t) / (1 - 1.5 * eps)
            y_cross = height * rng.uniform(0.4, 0.55)
            for k, (sz_sign, left, right) in enumerate(((1, "leg_front_left", "leg_front_right"),
                                                        (-1, "leg_back_left", "leg_back_right")), start=2):
                name = f"stretcher_{k}"
                self.add(name, "stretcher", [0.0, y_cross, sz_sign * z], [sx_half, st, st])
                self.edge(left, name, "side", "x")
                self.edge(right, name, "side", "x")
                names.append(name)
        return names

    def layout(self, category: str, variant: dict) -> Layout:
        return Layout(self.parts, self.support, self.symmetry, category=category,
                      extra={"procedural": variant})


def _variant(rng, variants, options):
    """A random variant among those that agree with the options given (None = free)."""
    fits = [v for v in variants if all(o is None or o == x for o, x in zip(options, v))]
    pick = fits[rng.integers(len(fits))] if fits else variants[rng.integers(len(variants))]
    return [x if o is None else o for o, x in zip(options, pick)]


def make_chair_layout(seed: int = 0, *, base: str | None = None, arms: bool | None = None,
                      stretchers: str | None = None, eps: float = 0.1) -> Layout:
    """A clean procedural chair layout.

    Parameters
    ----------
    seed : int
        Seeds the proportions and, for options left as None, the structural variant.
    base : {"legs", "swivel"}, optional
        Four legs, or a swivel/pedestal `base` under the seat.
    arms : bool, optional
    stretchers : {"none", "h", "box"}, optional
        Only with legs.
    eps : float, default=0.1
        The refinement's contact band the layout is built for.

    Examples
    --------
    >>> chair = make_chair_layout(3, base="legs", arms=True, stretchers="h")
    >>> sorted(p.label for p in chair.parts if p.label.startswith("arm"))
    ['arm_left', 'arm_right']
    >>> [g.parts for g in chair.equal_length_groups()]
    [('leg_front_left', 'leg_front_right', 'leg_back_left', 'leg_back_right')]
    """
    rng = np.random.default_rng(seed)
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    base, arms, stretchers = _variant(rng, CHAIR_VARIANTS, (base, arms, stretchers))
    check_in(base, "base", options=CHAIR_BASES)
    check_in(stretchers, "stretchers", options=STRETCHERS)
    if base == "swivel" and stretchers != "none":
        raise InvalidInputError(f"`stretchers` must be 'none' for a swivel chair; got {stretchers!r}")
    b = LayoutBuilder(eps)
    hw, hd, ht = rng.uniform(0.2, 0.28), rng.uniform(0.2, 0.27), rng.uniform(0.02, 0.035)
    leg_height = rng.uniform(0.36, 0.48)
    if base == "legs":
        half_t = rng.uniform(0.015, 0.03)
        inset = rng.uniform(0.0, 0.03)
        top = leg_height
        x, z = b.legs(rng, hw - inset, hd - inset, leg_height, half_t, "seat")
        b.stretchers(rng, stretchers, x, z, half_t, leg_height)
    else:
        bh = leg_height / 2.0
        b.add("base", "base", [0.0, bh, 0.0], [hw * rng.uniform(0.7, 0.95), bh, hd * rng.uniform(0.7, 0.95)])
        b.edge(GROUND, "base")
        b.edge("base", "seat")
        top = leg_height
    seat_y = b.above(top, ht)
    b.add("seat", "seat", [0.0, seat_y, 0.0], [hw, ht, hd])
    seat_top = seat_y + ht
    back_t, back_h = rng.uniform(0.015, 0.03), rng.uniform(0.16, 0.3)
    b.add("back", "back", [0.0, b.above(seat_top, back_h), -(hd - back_t)],
          [hw * rng.uniform(0.8, 1.0), back_h, back_t])
    b.edge("seat", "back")
    if arms:
        ax, ah = rng.uniform(0.02, 0.04), rng.uniform(0.09, 0.14)
        az = (hd - 2 * back_t) * rng.uniform(0.6, 0.9)
        zc = hd - az - rng.uniform(0.0, 0.02)  # flush with the front, clear of the back
        for sign, label in ((-1, "arm_left"), (1, "arm_right")):
            b.add(label, label, [sign * (hw - ax), b.above(seat_top, ah), zc], [ax, ah, az])
            b.edge("seat", label)
        b.mirror("arm_left", "arm_right")
    b.parts.sort(key=lambda p: _ORDER["chair"].index(p.label))
    return b.layout("chair", {"base": base, "arms": bool(arms), "stretchers": stretchers, "seed": int(seed)})


def make_table_layout(seed: int = 0, *, base: str | None = None, shelf: bool | None = None,
                      stretchers: str | None = None, eps: float = 0.1) -> Layout:
    """A clean procedural table layout.

    Parameters
    ----------
    seed : int
    base : {"legs", "pedestal", "column"}, optional
        Four legs, a centre leg on a foot, or a centre leg standing on the floor.
    shelf : bool, optional
        A shelf resting on the two side stretchers (needs ``stretchers="h"`` and legs).
    stretchers : {"none", "h", "box"}, optional
    eps : float, default=0.1

    Examples
    --------
    >>> table = make_table_layout(1, base="pedestal")
    >>> [(e.supporter, e.supported) for e in table.support]
    [('ground', 'foot'), ('foot', 'leg_center'), ('leg_center', 'top')]
    """
    rng = np.random.default_rng(seed)
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    base, shelf, stretchers = _variant(rng, TABLE_VARIANTS, (base, shelf, stretchers))
    check_in(base, "base", options=("legs", "pedestal", "column"))
    check_in(stretchers, "stretchers", options=STRETCHERS)
    if shelf and (base != "legs" or stretchers != "h"):
        raise InvalidInputError(f"`shelf` needs base='legs' and stretchers='h'; got base={base!r}, "
                                f"stretchers={stretchers!r}")
    if base != "legs" and stretchers != "none":
        raise InvalidInputError(f"`stretchers` must be 'none' for a {base} table; got {stretchers!r}")
    b = LayoutBuilder(eps)
    hw, hd, ht = rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.45), rng.uniform(0.015, 0.035)
    height = rng.uniform(0.62, 0.74)
    if base == "legs":
        half_t = rng.uniform(0.02, 0.04)
        x, z = b.legs(rng, hw - rng.uniform(0.0, 0.05), hd - rng.uniform(0.0, 0.04), height, half_t, "top")
        names = b.stretchers(rng, stretchers, x, z, half_t, height)
        if shelf:
            side = [p for p in b.parts if p.name in names[:2]]  # stretcher_0, stretcher_1
            st_top = side[0].center[1] + side[0].half_size[1]
            sh = rng.uniform(0.01, 0.02)
            reach_x = x + side[0].half_size[0]
            b.add("shelf", "shelf", [0.0, b.above(st_top, sh), 0.0],
                  [reach_x * rng.uniform(1.0, 1.05), sh, side[0].half_size[2] * rng.uniform(1.0, 1.05)])
            for name in names[:2]:
                b.edge(name, "shelf")
    elif base == "column":
        lw = rng.uniform(0.06, 0.12)
        b.add("leg_center", "leg_center", [0.0, height / 2.0, 0.0], [lw, height / 2.0, lw])
        b.edge(GROUND, "leg_center")
        b.edge("leg_center", "top")
    else:
        # thick enough that the centre leg's contact band (1.5 eps of its half height) ends inside it
        fh = max(rng.uniform(0.015, 0.03), 0.9 * eps * height / (2 - 1.5 * eps))
        b.add("foot", "foot", [0.0, fh, 0.0], [rng.uniform(0.2, 0.3), fh, rng.uniform(0.2, 0.3)])
        b.edge(GROUND, "foot")
        lh = (height - 2 * fh) / (2 - 1.5 * eps)  # from 1.5 eps lh inside the foot up to `height`
        lw = rng.uniform(0.03, 0.06)
        b.add("leg_center", "leg_center", [0.0, 2 * fh - 1.5 * eps * lh + lh, 0.0], [lw, lh, lw])
        b.edge("foot", "leg_center")
        b.edge("leg_center", "top")
    b.add("top", "top", [0.0, b.above(height, ht), 0.0], [hw, ht, hd])
    b.parts.sort(key=lambda p: _ORDER["table"].index(p.label))
    return b.layout("table", {"base": base, "shelf": bool(shelf), "stretchers": stretchers, "seed": int(seed)})


def make_stack_layout(seed: int = 0, *, n_parts: int, eps: float = 0.1) -> Layout:
    """A clean stack of posts and slabs (a benchmark family that scales): ``n_parts >= 2`` boxes.

    Levels of posts (4, or 2 when fewer parts remain) each carrying a slab, stacked on the previous slab;
    the first posts stand on the floor. Posts of a level mirror across x = 0 and share their length.
    Labels ``post`` and ``slab``; category ``"stack"`` (not a built-in category).

    >>> [make_stack_layout(0, n_parts=n).n_parts for n in (2, 6, 10, 30)]
    [2, 6, 10, 30]
    """
    if isinstance(n_parts, bool) or not isinstance(n_parts, int) or n_parts < 2:
        raise InvalidInputError(f"`n_parts` must be an integer >= 2; got {n_parts!r}")
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    rng = np.random.default_rng(seed)
    b = LayoutBuilder(eps)
    top, below, remaining, level = 0.0, None, n_parts, 0
    while remaining > 0:
        n_posts = 4 if remaining >= 5 else max(1, min(2, remaining - 1))
        if remaining == 1:  # a last slab on the previous one
            n_posts = 0
        hw, hd = rng.uniform(0.3, 0.5), rng.uniform(0.25, 0.4)
        post_t, post_h = rng.uniform(0.02, 0.04), rng.uniform(0.15, 0.3)
        slab_h = rng.uniform(0.015, 0.03)
        if below is not None:
            hw = min(hw, below.half_size[0])
            hd = min(hd, below.half_size[2])
        names = []
        spots = {4: [(-1, 1), (1, 1), (-1, -1), (1, -1)], 2: [(-1, 0), (1, 0)], 1: [(0, 0)], 0: []}[n_posts]
        post_y = b.above(top, post_h) if below is not None else post_h
        for k, (sx, sz) in enumerate(spots):
            name = f"post_{level}_{k}"
            b.add(name, "post", [sx * (hw - post_t), post_y, sz * (hd - post_t)],
                  [post_t, post_h, post_t] if n_posts > 1 else [hw * 0.3, post_h, hd * 0.3])
            b.edge(below.name if below is not None else GROUND, name)
            names.append(name)
        for left, right in ((0, 1), (2, 3))[: len(names) // 2]:
            b.mirror(names[left], names[right])
        post_top = post_y + post_h if names else top
        slab = b.add(f"slab_{level}", "slab", [0.0, b.above(post_top, slab_h) if (names or below) else slab_h, 0.0],
                     [hw, slab_h, hd])
        for name in names:
            b.edge(name, slab.name)
        if not names:
            b.edge(below.name if below is not None else GROUND, slab.name)
        remaining -= len(names) + 1
        top, below, level = slab.center[1] + slab.half_size[1], slab, level + 1
    return b.layout("stack", {"n_parts": n_parts, "seed": int(seed)})


def make_bookcase_layout(seed: int = 0, *, shelves: int | None = None, back: bool | None = None,
                         eps: float = 0.1) -> Layout:
    """A clean bookcase (a benchmark family of side-held parts): two side panels on the floor, a top board
    resting on them, ``shelves`` boards (2 to 6; default drawn from the seed) and optionally a back panel,
    each held from the side by both panels (``side`` supports along x, reaching 1.5 eps of their half
    width into each panel). The panels mirror across x = 0. Labels ``side``, ``top``, ``shelf``, ``back``;
    category ``"bookcase"`` (not a built-in category).

    >>> layout = make_bookcase_layout(0, shelves=3, back=True)
    >>> layout.n_parts, sorted({e.kind.value for e in layout.support})
    (7, ['below', 'side'])
    """
    rng = np.random.default_rng(seed)
    if shelves is None:
        shelves = int(rng.integers(2, 7))
    if isinstance(shelves, bool) or not isinstance(shelves, (int, np.integer)) or not 2 <= shelves <= 6:
        raise InvalidInputError(f"`shelves` must be an integer in [2, 6]; got {shelves!r}")
    if back is None:
        back = bool(rng.integers(2))
    eps = check_open_interval(eps, "eps", 0.0, 0.5)
    b = LayoutBuilder(eps)
    width, depth, height = rng.uniform(0.35, 0.6), rng.uniform(0.15, 0.3), rng.uniform(0.6, 1.0)
    # half thickness of the side panels: thick enough to take a board's band (1.5 eps of its half width)
    panel = rng.uniform(1.1, 1.4) * 0.75 * eps * width / (1 - 1.5 * eps)
    x_side = width - panel
    for name, sx in (("side_left", -1), ("side_right", 1)):
        b.add(name, "side", [sx * x_side, height, 0.0], [panel, height, depth])
        b.edge(GROUND, name)
    b.mirror("side_left", "side_right")
    inner = x_side - panel  # the panels' inner faces are at +-inner
    reach = inner / (1 - 1.5 * eps)  # half width of a board held by both panels
    board = rng.uniform(0.008, 0.015)
    top = b.add("top", "top", [0.0, b.above(2.0 * height, board), 0.0], [width, board, depth])
    b.edge("side_left", top.name)
    b.edge("side_right", top.name)
    gaps = np.sort(rng.uniform(0.1, 0.9, shelves - 1))
    levels = np.concatenate([[board / (2.0 * height) + 0.02], gaps]) * 2.0 * height
    for k, y in enumerate(levels):
        name = f"shelf_{k}"
        b.add(name, "shelf", [0.0, float(y), 0.0], [reach, board, depth * rng.uniform(0.85, 0.95)])
        b.edge("side_left", name, "side", "x")
        b.edge("side_right", name, "side", "x")
    if back:
        b.add("back", "back", [0.0, height, -depth + board], [reach, height * 0.95, board])
        b.edge("side_left", "back", "side", "x")
        b.edge("side_right", "back", "side", "x")
    return b.layout("bookcase", {"seed": int(seed), "shelves": int(shelves), "back": bool(back)})


_ORDER = {
    "chair": ("seat", "back", "arm_left", "arm_right", *_LEGS, "stretcher", "base"),
    "table": ("top", *_LEGS, "leg_center", "foot", "shelf", "stretcher"),
}
_MAKERS = {"chair": make_chair_layout, "table": make_table_layout}


def make_layout(category: str, seed: int = 0, **options) -> Layout:
    """A clean procedural layout of `category` (any built-in category, or "stack" with ``n_parts=``)."""
    from .procedural_objects import OBJECT_MAKERS

    makers = {**_MAKERS, **OBJECT_MAKERS, "stack": lambda seed, **o: make_stack_layout(seed=seed, **o)}
    if category not in makers:
        raise InvalidInputError(f"`category` must be one of {', '.join(map(repr, sorted(makers)))} for "
                                f"procedural layouts; got {category!r}")
    return makers[category](seed, **options)


def make_layouts(category: str, n: int, seed: int = 0, *, perturbed: bool = False, **options) -> list[Layout]:
    """`n` layouts of `category` from seeds ``seed, seed+1, ...``; optionally perturbed (same seeds)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise InvalidInputError(f"`n` must be an integer >= 0; got {n!r}")
    layouts = [make_layout(category, seed + k, **options) for k in range(n)]
    return [perturb(lay, seed + k) for k, lay in enumerate(layouts)] if perturbed else layouts


def perturb(layout: Layout, seed: int = 0, *, strength: float = 1.0) -> Layout:
    """Make a clean layout look like a generator's output (relations unchanged).

    Applies, in units of the layout size D and scaled by `strength`: small noise on every center
    (sigma 0.006 D) and half size (sigma 3 %); gaps and overlaps at contacts (supported parts moved up
    or down by up to 0.02 D); asymmetric partners (one of each symmetric pair moved along the plane
    normal by up to 0.015 D); unequal lengths in equal-length groups (up to 8 %); an off-centre supported
    part (the part supported by most others moved sideways by up to 0.03 D). Half sizes stay > 0.

    Examples
    --------
    >>> clean = make_chair_layout(0)
    >>> noisy = perturb(clean, 0)
    >>> bool((noisy.centers != clean.centers).any()), noisy.names == clean.names
    (True, True)
    """
    if not isinstance(layout, Layout):
        raise InvalidInputError(f"`layout` must be a Layout; got {type(layout).__name__}")
    strength = check_nonnegative(strength, "strength")
    rng = np.random.default_rng(seed)
    D = layout.size
    c = layout.centers.copy()
    h = layout.half_sizes.copy()
    c += rng.normal(0.0, 0.006 * D * strength, c.shape)
    h *= 1.0 + rng.normal(0.0, 0.03 * strength, h.shape)
    for edge in layout.support:
        if rng.random() < 0.4:
            c[layout.index(edge.supported), 1] += rng.uniform(-0.02, 0.02) * D * strength
    for sym in layout.symmetry:
        k = layout.index(sym.parts[rng.integers(2)])
        c[k] += sym.normal * rng.uniform(-0.015, 0.015) * D * strength
    for group in layout.equal_length_groups():
        t = "xyz".index(group.axis)
        for name in group.parts:
            h[layout.index(name), t] *= 1.0 + rng.uniform(-0.08, 0.08) * strength
    counts = np.zeros(layout.n_parts, dtype=int)
    for edge in layout.support:
        if edge.supporter != GROUND:
            counts[layout.index(edge.supported)] += 1
    if counts.max() >= 2:
        k = int(np.argmax(counts))
        c[k, [0, 2]] += rng.uniform(-0.03, 0.03, 2) * D * strength
    h = np.maximum(h, 0.25 * layout.half_sizes)
    _keep_side_order(layout, c)
    out = layout.with_boxes(c, h)
    return out.replace(extra={**out.extra, "perturbed": {"seed": int(seed), "strength": strength}})


def _keep_side_order(layout: Layout, c: np.ndarray) -> None:
    """Undo any noise that would flip which side a `side` supporter is on (it defines the edge)."""
    base = layout.centers
    for edge in layout.support:
        if edge.axis_name in ("x", "z") and edge.supporter != GROUND:
            t = "xyz".index(edge.axis_name)
            i, j = layout.index(edge.supporter), layout.index(edge.supported)
            if np.sign(c[i, t] - c[j, t]) != np.sign(base[i, t] - base[j, t]):
                c[i, t], c[j, t] = base[i, t], base[j, t]
