"""Structure-aware editing of a structured shape (part meshes + layout), the paper's "Editability".

Operations (each a method of :class:`ShapeEditor` and a JSON object for scripted sequences):

- ``{"op": "remove", "part": "arm_left"}``: the part and its symmetric partner go; relations that name
  them are dropped (equal-length groups keep their other members).
- ``{"op": "resize", "part": "leg_front_left", "half_size": {"y": 0.3}}``: half sizes set on the given
  axes; every member of an equal-length group of the part along that axis takes the same value (drag
  one leg longer, all legs follow).
- ``{"op": "move", "part": "back", "center": {"z": -0.2}}``: center coordinates set.
- ``{"op": "deform", "part": "back", "handle": {"axis": "y", "above": 0.8}, "offset": [0, 0, 0.05],
  "anchor": {"axis": "y", "below": 0.2}}``: as-rigid-as-possible deformation (libigl) of one part's
  mesh: the handle vertices (a slab of the part's box, in box fractions 0..1 along an axis, or explicit
  ``"vertices"``) move by ``offset``, the anchor vertices stay, the rest follows; the part's box becomes
  the deformed mesh's.

- ``{"op": "release", "part": "leg_front_left"}``: the part's coordinates that earlier edits hold are let
  go (the shape does not change); later edits may move them again.

After every operation the whole shape is refined exactly (:func:`sdm_core.refine`) with the edited
values as hard constraints (``fixed``: the coordinates the edit set, e.g. ``center.x`` of a move along x,
``half_size.y`` of a resize, the whole box of a deformed part; ``"fix": [names]`` on an operation also
holds other parts in place for that edit), and every part mesh is carried from its box to its refined
box. **Edits stay made**: every coordinate an accepted edit set stays a hard constraint of every later
edit until that edit is undone or its part released, so a later edit never moves an earlier edit's
part. An edit the relations (or earlier edits) cannot accommodate is rejected: the result is
infeasible, names the conflicting relations and the earlier edits among them ("contradicts edit 1 (move
leg_front_left ...) through symmetry leg_front_left <-> leg_front_right"), and the shape stays as it was.
Accepted edits form the history that :meth:`ShapeEditor.undo` walks back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from .._extras import require
from .._validation import MAX_COORDINATE, short_repr
from ..exceptions import InvalidInputError
from ..geometry.reconstruction import carry_mesh

__all__ = ["EditResult", "ShapeEditor", "StructuredShape"]

_AXES = {"x": 0, "y": 1, "z": 2}
_OPS = ("remove", "resize", "move", "deform", "release")


@dataclass(frozen=True)
class StructuredShape:
    """A layout and one mesh per part: ``parts`` holds ``(name, label, trimesh.Trimesh)`` in layout order."""

    layout: object
    parts: tuple

    def __post_init__(self):
        names = [name for name, _, _ in self.parts]
        if sorted(names) != sorted(self.layout.names):
            raise InvalidInputError(f"the part meshes {sorted(names)} must be the layout's parts "
                                    f"{sorted(self.layout.names)}")

    def mesh(self, name: str):
        for part, _, mesh in self.parts:
            if part == name:
                return mesh
        raise InvalidInputError(f"no part named {name!r}; parts: {list(self.layout.names)}")

    @classmethod
    def read(cls, path: str | PathLike, *, category=None) -> StructuredShape:
        """A shape folder (``layout.json`` + ``parts/``), or a folder / labeled mesh file of parts without
        a layout, which is analyzed first (support, symmetry, equal-length groups)."""
        from ..io.meshes import load_shape
        from ..io.shape_folder import read_shape_folder
        from ..support import analyze_layout

        root = Path(path)
        if (root / "layout.json").is_file():
            layout, parts = read_shape_folder(root)
            return cls(layout, tuple(parts))
        if category is not None and isinstance(category, str):
            from ..categories import get_category

            category = get_category(category)
        shape = load_shape(root, category=category)
        layout = analyze_layout(shape, category=category)
        return cls(layout, tuple((p.name, p.label, p.mesh) for p in shape.parts))

    def write(self, path: str | PathLike, *, refinement=None, watertight: bool = False, preview: bool = True) -> Path:
        from ..io.shape_folder import write_shape_folder

        return write_shape_folder(path, self.layout, self.parts, refinement=refinement, preview=preview,
                                  watertight=watertight)


@dataclass
class EditResult:
    """What one operation did: ``accepted`` is False when the refinement found no valid shape (then
    ``shape`` is the unchanged shape and ``refinement.conflict`` names the relations)."""

    operation: dict
    accepted: bool
    shape: StructuredShape
    refinement: object  # the RefineResult (None for a release)
    removed: tuple = field(default_factory=tuple)
    contradicts: tuple = field(default_factory=tuple)  # (edit number, its description) an infeasible edit meets
    released: tuple = field(default_factory=tuple)  # "part.center.x" coordinates a release let go

    @property
    def message(self) -> str:
        r = self.refinement
        if r is None:
            what = ", ".join(self.released) if self.released else "nothing (no earlier edit holds it)"
            return f"{_describe(self.operation)}: released {what}"
        if self.accepted:
            return f"{_describe(self.operation)}: {r.status.value}, objective {r.objective:.4g}"
        lines = [f"{_describe(self.operation)}: rejected ({r.status.value}: {r.message})"]
        if self.contradicts:
            others = [rel.describe() for rel in (r.conflict or ()) if rel.family != "fixed"]
            through = f" through {', '.join(others)}" if others else ""
            earlier = "; ".join(f"edit {k} ({text})" for k, text in self.contradicts)
            parts = sorted({text.split()[1] for _, text in self.contradicts})
            lines.append(f"  it contradicts {earlier}{through}; undo it or release "
                         f"{' and '.join(parts)} to let it go")
        lines += [f"  {relation.describe()}" for relation in (r.conflict or ())]
        return "\n".join(lines)


def _describe(op: dict) -> str:
    """One line for an operation: ``move leg_front_left center x=-0.2``, ``resize leg y=0.3 (fix seat)``."""
    kind, part = op.get("op"), op.get("part")
    text = f"{kind} {part}"
    if kind == "move" and isinstance(op.get("center"), dict):
        text += " center " + ",".join(f"{a}={v:g}" for a, v in op["center"].items())
    elif kind == "resize" and isinstance(op.get("half_size"), dict):
        text += " half size " + ",".join(f"{a}={v:g}" for a, v in op["half_size"].items())
    elif kind == "deform":
        text += f" by {tuple(op.get('offset', ()))}"
    if op.get("fix"):
        text += f" (fix {', '.join(op['fix'])})"
    return text


class ShapeEditor:
    """Edits on a :class:`StructuredShape`, each refined with the edit as hard constraints.

    Parameters
    ----------
    shape : StructuredShape
    backend, time_limit, alpha, eps
        Passed to :func:`sdm_core.refine` for every edit.
    ground_y : float, optional
        The floor; by default the lowest face of the shape before each edit (so that a lengthened leg
        lifts the shape instead of reaching below the floor).
    bound_pad : float, default=1.0
        The refinement's variable box, in D beyond the edited layout's bounding box (refine's default
        0.25 would refuse a move whose symmetric partner must follow past it).

    Attributes
    ----------
    held : dict of str to dict of str to int
        Per part, the coordinates earlier edits set (``"center.x"``, ``"half_size.y"``, ...) and the number
        (1-based, in :attr:`history`) of the edit that set each: hard constraints of every later edit.
    """

    def __init__(self, shape: StructuredShape, *, backend: str = "auto", time_limit: float = 30.0,
                 alpha: float = 10.0, eps: float = 0.1, ground_y: float | None = None, bound_pad: float = 1.0):
        self.shape = shape
        self.history: list[EditResult] = []
        self.held: dict[str, dict[str, int]] = {}  # part -> {"center.x": number of the edit that set it}
        self._states: list[tuple[StructuredShape, dict]] = []
        self._options = {"backend": backend, "time_limit": time_limit, "alpha": alpha, "eps": eps,
                         "ground_y": ground_y, "bound_pad": bound_pad}

    # -- operations -------------------------------------------------------------------------------

    def remove(self, part: str, *, fix=()) -> EditResult:
        return self.apply({"op": "remove", "part": part, "fix": list(fix)})

    def resize(self, part: str, *, fix=(), **half_size) -> EditResult:
        return self.apply({"op": "resize", "part": part, "half_size": half_size, "fix": list(fix)})

    def move(self, part: str, *, fix=(), **center) -> EditResult:
        return self.apply({"op": "move", "part": part, "center": center, "fix": list(fix)})

    def deform(self, part: str, *, offset, handle, anchor=None, fix=()) -> EditResult:
        op = {"op": "deform", "part": part, "offset": list(map(float, offset)), "handle": handle, "fix": list(fix)}
        if anchor is not None:
            op["anchor"] = anchor
        return self.apply(op)

    def release(self, part: str) -> EditResult:
        """Let go of the coordinates of `part` that earlier edits hold (see the module docstring)."""
        return self.apply({"op": "release", "part": part})

    def run(self, operations) -> list[EditResult]:
        """Apply a sequence of operations (JSON objects); stops at the first rejected one."""
        results = []
        for op in operations:
            results.append(self.apply(op))
            if not results[-1].accepted:
                break
        return results

    def undo(self) -> StructuredShape:
        """Go back one accepted edit; returns the restored shape."""
        if not self._states:
            raise InvalidInputError("nothing to undo: no edit has been accepted")
        self.shape, self.held = self._states.pop()
        self.history.pop()
        return self.shape

    # -- the machinery ----------------------------------------------------------------------------

    def apply(self, op: dict) -> EditResult:
        """Apply one operation (see the module docstring for the JSON form)."""
        from ..refine import refine

        op = self._check(op)
        layout = self.shape.layout
        meshes = {name: mesh for name, _, mesh in self.shape.parts}
        boxes = {p.name: (p.center.copy(), p.half_size.copy()) for p in layout.parts}  # before the edit
        removed: tuple = ()
        kind, name = op["op"], op["part"]
        if kind == "release":
            released = tuple(f"{name}.{coord}" for coord in sorted(self.held.get(name, {})))
            self._states.append((self.shape, self.held))
            self.held = {part: coords for part, coords in self.held.items() if part != name}
            done = EditResult(op, True, self.shape, None, released=released)
            self.history.append(done)
            return done
        sets: dict[str, set] = {}  # the coordinates this edit sets: held from now on
        if kind == "remove":
            partner = _partner(layout, name)
            removed = tuple(n for n in (name, partner) if n is not None)
            layout = _without(layout, set(removed))
        elif kind == "resize":
            centers, halves = layout.centers.copy(), layout.half_sizes.copy()
            for axis, value in op["half_size"].items():
                a = _AXES[axis]
                members = {name}
                for group in layout.equal_length_groups():
                    if name in group.parts and _AXES[group.axis] == a:
                        members |= set(group.parts)
                for member in members:
                    halves[layout.names.index(member), a] = value
            layout = layout.with_boxes(centers, halves)
            sets[name] = {f"half_size.{axis}" for axis in op["half_size"]}
        elif kind == "move":
            centers = layout.centers.copy()
            k = layout.names.index(name)
            for axis, value in op["center"].items():
                centers[k, _AXES[axis]] = value
            layout = layout.with_boxes(centers, layout.half_sizes)
            sets[name] = {f"center.{axis}" for axis in op["center"]}
        else:  # deform
            mesh = meshes[name]
            moved = _arap(mesh, op, layout.part(name))
            meshes[name] = moved
            lo, hi = moved.vertices.min(axis=0), moved.vertices.max(axis=0)
            boxes[name] = ((lo + hi) / 2.0, np.maximum((hi - lo) / 2.0, 1e-9))
            centers, halves = layout.centers.copy(), layout.half_sizes.copy()
            k = layout.names.index(name)
            centers[k], halves[k] = boxes[name]
            layout = layout.with_boxes(centers, halves)
            sets[name] = {f"{what}.{axis}" for what in ("center", "half_size") for axis in "xyz"}
        # hard constraints: what earlier edits set, what this one sets, and the parts the edit's "fix" names
        holding: dict[str, set] = {part: set(coords) for part, coords in self.held.items() if part in layout.names}
        for part, coords in sets.items():
            holding.setdefault(part, set()).update(coords)
        for part in op.get("fix", []):
            if part in layout.names:
                holding.setdefault(part, set()).update(f"{w}.{a}" for w in ("center", "half_size") for a in "xyz")
        fixed = {k: list(v) for k, v in layout.fixed.items() if k in layout.names and k not in holding}
        fixed.update({part: _compact(coords) for part, coords in holding.items()})
        layout = layout.replace(fixed=fixed)
        # the floor stays where it was before the edit (a lengthened leg must lift the chair, not sink)
        ground = self._options.get("ground_y")
        if ground is None:
            ground = float(self.shape.layout.bounds[0][1])
        result = refine(layout, **{**self._options, "ground_y": ground})
        if result.layout is None or result.status.value != "optimal":
            return EditResult(op, False, self.shape, result, removed, contradicts=self._contradicted(result))
        refined = result.layout.replace(fixed={})
        parts = []
        for part_name, label, _ in self.shape.parts:
            if part_name in removed:
                continue
            src = _Box(*boxes[part_name])
            dst = refined.part(part_name)
            parts.append((part_name, label, carry_mesh(meshes[part_name], src, dst)))
        new = StructuredShape(refined, tuple(parts))
        self._states.append((self.shape, self.held))
        number = len(self.history) + 1
        held = {part: dict(coords) for part, coords in self.held.items() if part not in removed}
        for part, coords in sets.items():
            held.setdefault(part, {}).update(dict.fromkeys(coords, number))
        self.shape, self.held = new, held
        accepted = EditResult(op, True, new, result, removed)
        self.history.append(accepted)
        return accepted

    def _contradicted(self, result) -> tuple:
        """(number, description) of the earlier edits whose held coordinates are in the conflict."""
        numbers = set()
        for relation in result.conflict or ():
            if relation.family != "fixed":
                continue
            part = relation.parts[0]
            what, _, axis = relation.key[1].partition(".")
            for coord, number in self.held.get(part, {}).items():
                if coord.partition(".")[0] == what and (not axis or coord.endswith("." + axis)):
                    numbers.add(number)
        return tuple((k, _describe(self.history[k - 1].operation)) for k in sorted(numbers))

    def _check(self, op) -> dict:
        if not isinstance(op, dict):
            raise InvalidInputError(f"an edit must be a JSON object with 'op' and 'part'; got {op!r}")
        kind = op.get("op")
        if kind not in _OPS:
            raise InvalidInputError(f"`op` must be one of {list(_OPS)}; got {kind!r}")
        names = self.shape.layout.names
        if not isinstance(op.get("part"), str) or op.get("part") not in names:
            raise InvalidInputError(f"`part` of the {kind} edit must be one of the shape's parts {list(names)}; "
                                    f"got {short_repr(op.get('part'))}")
        if kind == "release":
            if set(op) - {"op", "part"}:
                raise InvalidInputError(f"the release edit takes only `part`; got {sorted(set(op) - {'op', 'part'})}")
            return dict(op)
        fix = op.get("fix", [])
        if fix is None:
            fix = []
        if not isinstance(fix, (list, tuple)):
            raise InvalidInputError(f"`fix` must be a list of part names; got {short_repr(fix)}"
                                    + (f" (write [{fix!r}])" if isinstance(fix, str) else ""))
        for other in fix:
            if not isinstance(other, str) or other not in names:
                raise InvalidInputError(f"`fix` names {short_repr(other)}, which is not a part of the shape {list(names)}")
        key = {"resize": "half_size", "move": "center"}.get(kind)
        if key is not None:
            values = op.get(key)
            if not isinstance(values, dict) or not values:
                raise InvalidInputError(f"the {kind} edit needs `{key}`: an object of axis -> value, e.g. "
                                        f"{{\"y\": 0.3}}; got {values!r}")
            for axis, value in values.items():
                if axis not in _AXES:
                    raise InvalidInputError(f"`{key}` axes must be x, y or z; got {axis!r}")
                if (not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value)
                        or abs(value) > MAX_COORDINATE):
                    raise InvalidInputError(f"`{key}.{axis}` must be a finite number within +-{MAX_COORDINATE:g}; "
                                            f"got {short_repr(value)}")
                if key == "half_size" and value <= 0:
                    raise InvalidInputError(f"`half_size.{axis}` must be > 0; got {value} (remove the part instead)")
        if kind == "deform":
            offset = op.get("offset")
            if not (isinstance(offset, (list, tuple)) and len(offset) == 3 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                    and abs(v) <= MAX_COORDINATE for v in offset)):
                raise InvalidInputError(f"`offset` of the deform edit must be 3 finite numbers within "
                                        f"+-{MAX_COORDINATE:g}; got {short_repr(offset)}")
            if "handle" not in op:
                raise InvalidInputError("the deform edit needs `handle`: {\"axis\": \"y\", \"above\": 0.8} or "
                                        "{\"vertices\": [indices]}")
        return dict(op)


def _compact(coords: set) -> list[str]:
    """FIXABLE entries for a set of "center.x"-style coordinates (a whole attribute where all three are)."""
    out = []
    for what in ("center", "half_size"):
        axes = [a for a in "xyz" if f"{what}.{a}" in coords]
        out += [what] if len(axes) == 3 else [f"{what}.{a}" for a in axes]
    return out


@dataclass(frozen=True)
class _Box:
    center: np.ndarray
    half_size: np.ndarray


def _partner(layout, name: str):
    for pair in layout.symmetry:
        if name in pair.parts:
            return pair.parts[1] if pair.parts[0] == name else pair.parts[0]
    return None


def _without(layout, gone: set):
    """`layout` without the parts in `gone` and every relation that names one of them."""
    from ..structures import EqualLength, Layout

    if len(gone) >= layout.n_parts:
        raise InvalidInputError(f"removing {sorted(gone)} would leave no part")
    equal = None
    if layout.equal_length is not None:
        equal = []
        for g in layout.equal_length:
            rest = tuple(p for p in g.parts if p not in gone)
            if len(rest) >= 2:
                equal.append(EqualLength(rest, g.axis, g.extra))
    return Layout([p for p in layout.parts if p.name not in gone],
                  [e for e in layout.support if e.supporter not in gone and e.supported not in gone],
                  [s for s in layout.symmetry if not set(s.parts) & gone], equal_length=equal,
                  fixed={k: v for k, v in layout.fixed.items() if k not in gone}, category=layout.category,
                  up_axis=layout.up_axis, extra=layout.extra)


def _select(vertices: np.ndarray, spec, box, what: str) -> np.ndarray:
    """Vertex indices chosen by ``{"vertices": [...]}`` or a slab ``{"axis", "above" | "below"}`` in box
    fractions."""
    if isinstance(spec, dict) and "vertices" in spec:
        index = np.asarray(spec["vertices"], dtype=np.int64)
        if index.ndim != 1 or not len(index) or index.min() < 0 or index.max() >= len(vertices):
            raise InvalidInputError(f"`{what}.vertices` must be indices in [0, {len(vertices)}); got {spec['vertices']!r}")
        return np.unique(index)
    if not isinstance(spec, dict) or spec.get("axis") not in _AXES or not ({"above", "below"} & set(spec)):
        raise InvalidInputError(f"`{what}` must be {{\"axis\": \"x|y|z\", \"above\": f}} or {{..., \"below\": f}} "
                                f"(f a fraction of the part's box) or {{\"vertices\": [...]}}; got {spec!r}")
    a = _AXES[spec["axis"]]
    lo = box.center[a] - box.half_size[a]
    t = (vertices[:, a] - lo) / max(2.0 * box.half_size[a], 1e-12)
    mask = np.ones(len(vertices), dtype=bool)
    if "above" in spec:
        mask &= t >= float(spec["above"])
    if "below" in spec:
        mask &= t <= float(spec["below"])
    index = np.flatnonzero(mask)
    if not len(index):
        raise InvalidInputError(f"`{what}` {spec!r} selects no vertex of the part; widen the slab")
    return index


def _arap(mesh, op: dict, part):
    """The part's mesh deformed as rigidly as possible with the handle moved and the anchor held."""
    igl = require("igl")
    trimesh = require("trimesh")

    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    handle = _select(v, op["handle"], part, "handle")
    anchor = _select(v, op["anchor"], part, "anchor") if "anchor" in op else np.zeros(0, dtype=np.int64)
    anchor = np.setdiff1d(anchor, handle)
    b = np.concatenate([handle, anchor]).astype(np.int32)
    bc = np.concatenate([v[handle] + np.asarray(op["offset"], dtype=float), v[anchor]])
    data = igl.ARAPData()
    data.max_iter = 20
    igl.arap_precomputation(v, f, 3, b, data)
    out = igl.arap_solve(np.ascontiguousarray(bc), data, v.copy())
    if not np.isfinite(out).all():
        raise InvalidInputError(f"the deformation of {part.name!r} has no solution (a piece of the mesh holds no "
                                "handle or anchor vertex); add an anchor on every piece")
    return trimesh.Trimesh(out, f, process=False)
