"""`sdm edit SHAPE_DIR -o OUT_DIR --remove arm_left --resize leg_front_left y=0.3 ...`: structure-aware edits.

SHAPE_DIR is a shape folder (``layout.json`` + ``parts/``, as `sdm generate` writes it); a folder of
labeled part meshes without ``layout.json`` (or a labeled mesh file) is analyzed first. Operations run in
this order: the ``--script`` file (a JSON list of operations, see :mod:`sdm_core.editing`),
then every ``--remove``, ``--resize``, ``--move``, ``--deform`` and ``--release`` in the order given on
the command line. Each edit is refined exactly with the edited values held, and they stay held for every
later edit (an edit that contradicts an earlier one is refused, naming it) until ``--release PART`` lets
them go; OUT_DIR is the edited shape folder, with ``edits.png`` (the shape before and after every edit)
and ``edits.json`` (each edit's refinement report).

``--deform PART handle=y>0.8 offset=0,0,0.05 [anchor=y<0.2]``: the vertices of the part above (``>``) or
below (``<``) a fraction of its box along an axis move by the offset, the anchor's stay, the rest
follows as rigidly as possible.

Exit codes: 0 all edits applied; 3 an edit is impossible (the conflicting relations are printed and
nothing is written); 1 bad input.
"""

from __future__ import annotations

import argparse
import json

from . import _args


class _Ordered(argparse.Action):
    """Collects --remove/--resize/--move/--deform/--release in command-line order."""

    def __call__(self, parser, namespace, values, option_string=None):
        ops = getattr(namespace, "ops", None) or []
        ops.append((self.dest, values))
        namespace.ops = ops


def add_parser(sub) -> None:
    p = sub.add_parser("edit", help="edit a shape (remove, resize, move, deform) with exact refinement",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("shape", help="shape folder (or a folder of labeled part meshes, analyzed first)")
    p.add_argument("-o", "--output", required=True, help="shape folder to write")
    p.add_argument("--remove", action=_Ordered, metavar="PART", help="remove a part and its symmetric partner")
    p.add_argument("--resize", action=_Ordered, nargs=2, metavar=("PART", "AXIS=HALF[,AXIS=HALF]"),
                   help="set half sizes (its equal-length group follows)")
    p.add_argument("--move", action=_Ordered, nargs=2, metavar=("PART", "AXIS=VALUE[,AXIS=VALUE]"),
                   help="set center coordinates")
    p.add_argument("--deform", action=_Ordered, nargs="+", metavar="PART handle=y>0.8 offset=X,Y,Z [anchor=y<0.2]",
                   help="deform a part's mesh (as-rigid-as-possible): handle vertices move by offset")
    p.add_argument("--release", action=_Ordered, metavar="PART",
                   help="let go of what earlier edits hold of PART (later edits may move it)")
    p.add_argument("--script", help="JSON file: a list of operations applied first")
    _args.add_category(p, "a part folder that has no layout.json")
    p.add_argument("--backend", default="auto", help="refinement backend (default auto)")
    p.add_argument("--watertight", action="store_true", help="also write watertight.obj (the union of the parts)")
    p.add_argument("--no-png", action="store_true", help="skip edits.png")
    p.set_defaults(run=run, ops=None)


def _axes(text: str, flag: str) -> dict:
    from ..exceptions import InvalidInputError

    out = {}
    for item in text.split(","):
        axis, sep, value = item.partition("=")
        try:
            out[axis.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or axis.strip() not in ("x", "y", "z"):
            raise InvalidInputError(f"{flag} values must look like y=0.3 or x=0.1,z=0.2; got {text!r}")
    return out


def _slab(text: str, flag: str) -> dict:
    """``y>0.8`` -> {"axis": "y", "above": 0.8}; ``y<0.2`` -> {"axis": "y", "below": 0.2}."""
    from ..exceptions import InvalidInputError

    for sign, key in ((">", "above"), ("<", "below")):
        axis, sep, value = text.partition(sign)
        if sep and axis.strip() in ("x", "y", "z"):
            try:
                return {"axis": axis.strip(), key: float(value)}
            except ValueError:
                break
    raise InvalidInputError(f"{flag} must look like y>0.8 (vertices above 80% of the box along y) or x<0.2; "
                            f"got {text!r}")


def _deform(values: list, flag: str = "--deform") -> dict:
    from ..exceptions import InvalidInputError

    if len(values) < 3:
        raise InvalidInputError(f"{flag} needs PART handle=AXIS>FRACTION offset=X,Y,Z [anchor=AXIS<FRACTION]; got "
                                f"{' '.join(values)!r}")
    op = {"op": "deform", "part": values[0]}
    for item in values[1:]:
        key, sep, value = item.partition("=")
        if not sep or key not in ("handle", "offset", "anchor") or key in op:
            raise InvalidInputError(f"{flag} takes handle=..., offset=... and anchor=... once each; got {item!r}")
        if key == "offset":
            try:
                offset = [float(v) for v in value.split(",")]
            except ValueError:
                offset = []
            if len(offset) != 3:
                raise InvalidInputError(f"{flag} offset must be three numbers like offset=0,0,0.05; got {value!r}")
            op["offset"] = offset
        else:
            op[key] = _slab(value, f"{flag} {key}")
    for key in ("handle", "offset"):
        if key not in op:
            raise InvalidInputError(f"{flag} {values[0]} needs {key}=...: e.g. handle=y>0.8 offset=0,0,0.05")
    return op


def run(args) -> int:
    from pathlib import Path

    from .._json import strict_json_loads
    from ..editing import ShapeEditor, StructuredShape
    from ..exceptions import InvalidInputError
    from ..io import atomic_write_text

    operations = []
    if args.script:
        try:
            text = Path(args.script).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            reason = err.strerror if isinstance(err, OSError) and err.strerror else "not UTF-8 text"
            raise InvalidInputError(f"--script {args.script!r} cannot be read: {reason}") from None
        script = strict_json_loads(text, source=f"--script {args.script!r}")
        if not isinstance(script, list):
            raise InvalidInputError(f"--script {args.script!r} must hold a JSON list of operations; got "
                                    f"{type(script).__name__}")
        operations += script
    for kind, values in args.ops or []:
        if kind == "remove":
            operations.append({"op": "remove", "part": values})
        elif kind == "resize":
            operations.append({"op": "resize", "part": values[0], "half_size": _axes(values[1], "--resize")})
        elif kind == "move":
            operations.append({"op": "move", "part": values[0], "center": _axes(values[1], "--move")})
        elif kind == "deform":
            operations.append(_deform(list(values)))
        else:
            operations.append({"op": "release", "part": values})
    if not operations:
        raise InvalidInputError("no edit given: use --remove, --resize, --move, --deform, --release or --script")
    shape = StructuredShape.read(args.shape, category=_args.category_of(args, args.shape))
    editor = ShapeEditor(shape, backend=args.backend)
    states, titles = [shape], ["input"]
    for op in operations:
        result = editor.apply(op)
        print(result.message)
        if not result.accepted:
            print("nothing written")
            return 3
        if result.refinement is not None:  # a release changes nothing to draw
            states.append(result.shape)
            titles.append(f"{op['op']} {op['part']}")
    out = Path(args.output)
    refined = [r.refinement for r in editor.history if r.refinement is not None]
    editor.shape.write(out, refinement=refined[-1] if refined else None, watertight=args.watertight, preview=True)
    reports = [{"operation": r.operation, "removed": list(r.removed), "released": list(r.released),
                "refinement": None if r.refinement is None else r.refinement.report()} for r in editor.history]
    atomic_write_text(out / "edits.json", json.dumps(reports, indent=1, default=float) + "\n")
    if not args.no_png:
        from ..io.preview import render_meshes_png

        render_meshes_png([[m for _, _, m in s.parts] for s in states], out / "edits.png", titles=titles,
                          columns=min(len(states), 5))
    print(f"wrote {out} ({len(editor.history)} edits)")
    return 0
