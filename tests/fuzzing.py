"""Bad inputs, made by seeded mutation of valid ones, and the rule they are judged by.

Used by ``tests/test_fuzz.py`` (hypothesis draws the seeds) and ``benchmarks/fuzz.py`` (10,000+ cases
through the CLI and the API). Every case writes only below its own sandbox folder; a run passes when
no case raises anything but an :class:`~sdm_core.exceptions.SdmError` from the API, no command lets an
exception escape (a traceback), no file appears outside the case's output folder, and every case
answers in bounded time.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import random
import time
from dataclasses import dataclass
from pathlib import Path

DATA = Path(__file__).parent / "io" / "data" / "structurenet_chair.json"
TETRA = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"

JUNK = [None, True, False, 0, -1, 0.5, -0.0, 1e308, -1e308, 5e-324, 10 ** 30, "", " ", "0.5", "x", "seat",
        "ground", "below", "side", "../../X", "a/b", "a\x00b", "leg\u202eright", "\n", ".hidden", "CON", "s" * 300,
        [], [0], [0, 0], [0, 0, 0], [1e308, 1e308, 0, 0], [0, 0, 0, 0], ["0.5", True, None], [[0, 0, 0]],
        {}, {"a": 1}, {"name": "x"}, [[[[[]]]]]]

KINDS = ("layout", "structurenet", "partfolder", "obj", "edit", "shapefolder")


def layout_documents() -> list[dict]:
    """Valid sdm-layout documents to mutate: perturbed chairs, tables and stacks, a refined chair."""
    from sdm_core.datasets import make_chair_layout, make_stack_layout, make_table_layout, perturb
    from sdm_core.io import layout_to_dict
    from sdm_core.refine import refine

    docs = [layout_to_dict(perturb(make_chair_layout(s), s)) for s in range(3)]
    docs += [layout_to_dict(perturb(make_table_layout(s), s)) for s in range(2)]
    docs.append(layout_to_dict(perturb(make_stack_layout(1, n_parts=6), 1)))
    result = refine(perturb(make_chair_layout(5), 5))
    docs.append(layout_to_dict(result.layout.replace(extra={**result.layout.extra, "refinement": result.report()})))
    return docs


def _slots(node, path=()):
    """Every (container, key) inside `node`, depth first."""
    if isinstance(node, dict):
        for key in list(node):
            yield node, key
            yield from _slots(node[key])
    elif isinstance(node, list):
        for k in range(len(node)):
            yield node, k
            yield from _slots(node[k])


def _strings(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    if isinstance(node, dict):
        return [t for v in node.values() for t in _strings(v)]
    if isinstance(node, list):
        return [t for v in node for t in _strings(v)]
    return []


def _plausible(container, key, doc, rng: random.Random) -> None:
    """A change a careless tool could make and that may still be valid: a nudged number, another name or
    kind of the same document, an entry dropped."""
    value = container[key]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        container[key] = value * rng.uniform(0.5, 1.5) + rng.uniform(-0.05, 0.05)
    elif isinstance(value, str):
        container[key] = rng.choice(_strings(doc) + ["below", "above", "side", "x", "y", "z", "center",
                                                      "half_size"])
    elif isinstance(value, list) and value:
        value.pop(rng.randrange(len(value)))
    elif isinstance(container, dict):
        del container[key]


def mutate_document(doc, rng: random.Random) -> str:
    """JSON text of `doc` after 1-3 mutations (hostile, careless or plausible) and maybe a textual one."""
    doc = copy.deepcopy(doc)
    for _ in range(rng.randint(1, 3)):
        slots = list(_slots(doc))
        if not slots:
            break
        container, key = rng.choice(slots)
        move = rng.random()
        if move < 0.35:
            _plausible(container, key, doc, rng)
        elif move < 0.6:
            container[key] = copy.deepcopy(rng.choice(JUNK))
        elif move < 0.67 and isinstance(container, dict):
            del container[key]
        elif move < 0.74 and isinstance(container, list):
            container.append(copy.deepcopy(container[key]))  # a repeated entry
        elif move < 0.84 and isinstance(container[key], (int, float)) and not isinstance(container[key], bool):
            container[key] = container[key] * rng.choice([-1, 0, 1e6, 1e300, 1e-300])
        elif move < 0.94 and isinstance(container[key], str):
            container[key] = rng.choice(["../", "..\\", "\x00", "\u202e", "/", ".", " "]) + container[key]
        else:
            container[key] = {"deep": [copy.deepcopy(container[key])]}
    text = json.dumps(doc, allow_nan=True)
    move = rng.random()
    if move < 0.05:
        text = text[: rng.randint(0, len(text))]  # truncated
    elif move < 0.09:
        text = text.replace('"version": 1', '"version": 1, "version": 1', 1)  # a duplicate key
    elif move < 0.13:
        text = text.replace("0.", rng.choice(["NaN, 0.", "1e999, 0.", "9" * 400 + ", 0."]), 1)
    elif move < 0.16:
        depth = rng.choice([70, 600, 3000])
        text = text[:-1] + ', "nest": ' + "[" * depth + "]" * depth + "}"
    elif move < 0.2:
        pos = rng.randrange(len(text))
        text = text[:pos] + chr(rng.randrange(32, 0x3000)) + text[pos + 1:]
    return text


def mutate_obj(text: str, rng: random.Random) -> str:
    """A labeled OBJ text with 1-3 line-level mutations."""
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        k = rng.randrange(len(lines))
        tokens = lines[k].split()
        move = rng.random()
        if move < 0.25 and len(tokens) > 1:
            tokens[rng.randrange(1, len(tokens))] = rng.choice(["x", "1e308", "nan", "inf", "0", "-99", "99", "1/2/3/4",
                                                                "", "1e400", "-0"])
        elif move < 0.4 and len(tokens) > 1:
            tokens.pop()
        elif move < 0.55:
            tokens = ["g", rng.choice(["../../X", "a/b", "leg\u202e", ".h", "CON", "", "seat"])]
        elif move < 0.7:
            tokens = ["f"] + [str(rng.randint(-20, 20)) for _ in range(rng.randint(1, 5))]
        elif move < 0.8:
            tokens = ["v"] + [rng.choice(["0", "1", "1e308", "-1e200", "x"]) for _ in range(rng.randint(0, 4))]
        elif move < 0.9:
            lines.insert(k, "\x00\xff garbage")
        else:
            del lines[k]
            continue
        lines[k] = " ".join(tokens)
    return "\n".join(lines) + "\n"


def labeled_obj() -> str:
    """A small valid labeled OBJ: a seat slab on four legs."""
    import numpy as np

    out, offset = [], 0
    boxes = [("seat", [0, 0.45, 0], [0.25, 0.03, 0.25])] + [
        (name, [x, 0.21, z], [0.02, 0.21, 0.02]) for name, x, z in (
            ("leg_front_left", -0.2, 0.2), ("leg_front_right", 0.2, 0.2), ("leg_back_left", -0.2, -0.2),
            ("leg_back_right", 0.2, -0.2))]
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6), (0, 2, 6),
             (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    for name, center, half in boxes:
        out.append(f"g {name}")
        out += [f"v {x:.6g} {y:.6g} {z:.6g}" for x, y, z in np.asarray(center) + corners * half]
        out += [f"f {a + 1 + offset} {b + 1 + offset} {c + 1 + offset}" for a, b, c in faces]
        offset += 8
    return "\n".join(out) + "\n"


def edit_script(rng: random.Random, names) -> str:
    ops = []
    for _ in range(rng.randint(1, 3)):
        kind = rng.choice(["remove", "resize", "resize", "move", "move", "deform", "explode", None])
        op = {"op": kind, "part": rng.choice(list(names)) if rng.random() < 0.7 else rng.choice(JUNK[:20])}
        key = "half_size" if kind == "resize" else "center"
        if rng.random() < 0.6:
            op[key] = {rng.choice("xyz"): rng.uniform(0.01, 0.4)}  # a plausible edit
        elif rng.random() < 0.7:
            op[key] = rng.choice([{"y": -1}, {"w": 1}, {"x": "0.5"}, {"x": 1e300}, [], None, {"y": True},
                                  {"y": 1e-300}, {"y": 100.0}])
        if rng.random() < 0.3:
            op["fix"] = rng.choice([list(names)[:1], "body", [None], [[]], "b", 3])
        if op["op"] == "deform" or rng.random() < 0.2:
            op.update(offset=rng.choice([[0, 0.1, 0], [1e308, 0, 0], [0, 0], "x", [None, 0, 0]]),
                      handle=rng.choice([{"axis": "y", "above": 0.8}, {"vertices": [0, 1]}, {"vertices": [-5]},
                                         {"axis": "w"}, "top", None, {"vertices": [10 ** 12]}]))
        ops.append(op)
    if rng.random() < 0.15:
        return json.dumps(ops)[:-1]  # truncated
    return json.dumps(rng.choice([ops] * 6 + [{"ops": ops}, ops[0]]))


@dataclass
class Outcome:
    kind: str
    seed: int
    via: str  # "api" or "cli"
    ok: bool  # the answer was a result or a clean error
    error: str  # the exception that escaped (a traceback), or ""
    exit_code: int | None
    seconds: float
    outside: list  # files written outside the case's output folder
    answer: str = ""  # API: "result", "SdmError" or "traceback"


def _files(root: Path) -> set:
    return {p for p in root.rglob("*") if p.is_file()}


class Case:
    """One bad input in its own sandbox: ``sandbox/in`` (inputs), ``sandbox/out`` (outputs)."""

    def __init__(self, kind: str, seed: int, sandbox: Path, fixtures: dict):
        self.kind, self.seed, self.root = kind, seed, sandbox
        self.inputs, self.out = sandbox / "in", sandbox / "out"
        self.inputs.mkdir(parents=True)
        rng = random.Random(f"{kind}-{seed}")
        if kind == "layout":
            self.path = self.inputs / "layout.json"
            self.path.write_text(mutate_document(rng.choice(fixtures["layouts"]), rng), encoding="utf-8",
                                 errors="surrogatepass")
        elif kind == "structurenet":
            self.path = self.inputs / "structurenet.json"
            self.path.write_text(mutate_document(fixtures["structurenet"], rng), encoding="utf-8",
                                 errors="surrogatepass")
        elif kind == "partfolder":
            self.path = self.inputs / "parts"
            self.path.mkdir()
            names = ["seat", "leg_front_left", "leg_front_right"]
            for name in names:
                (self.path / f"{name}.obj").write_text(TETRA if rng.random() < 0.9 else mutate_obj(TETRA, rng))
            manifest = {"parts": [{"file": f"{n}.obj", "label": n, "name": n} for n in names]}
            (self.path / "parts.json").write_text(mutate_document(manifest, rng), encoding="utf-8",
                                                  errors="surrogatepass")
        elif kind == "obj":
            self.path = self.inputs / "chair.obj"
            self.path.write_text(mutate_obj(fixtures["obj"], rng), encoding="utf-8", errors="surrogatepass")
        elif kind in ("edit", "shapefolder"):
            import shutil

            self.path = self.inputs / "shape"
            shutil.copytree(fixtures["shape_folder"], self.path)
            if kind == "edit":
                self.script = self.inputs / "edits.json"
                self.script.write_text(edit_script(rng, fixtures["shape_names"]))
            else:
                doc = json.loads((self.path / "layout.json").read_text())
                (self.path / "layout.json").write_text(mutate_document(doc, rng), encoding="utf-8",
                                                       errors="surrogatepass")
        else:
            raise ValueError(kind)
        self._before = _files(self.root)

    def cli_args(self) -> list[list[str]]:
        p, o = str(self.path), self.out
        script = str(getattr(self, "script", ""))
        return {
            "layout": [["validate", p], ["refine", p, "-o", str(o / "r.json"), "--report", str(o / "rep.json"),
                                         "--time-limit", "5"]],
            "structurenet": [["convert", p, "-o", str(o / "c.json"), "--category", "chair"]],
            "partfolder": [["analyze", p, "-o", str(o / "a.json"), "--category", "chair"]],
            "obj": [["analyze", p, "-o", str(o / "a.json")]],
            "edit": [["edit", p, "-o", str(o / "edited"), "--script", script, "--no-png"]],
            "shapefolder": [["refine", p, "-o", str(o / "refined"), "--meshes", "--time-limit", "5"],
                            ["edit", p, "-o", str(o / "edited"), "--remove", "handle", "--no-png"]],
        }[self.kind]

    def api(self) -> None:
        """The library calls a pipeline would make on this input (an SdmError is a clean answer)."""
        from sdm_core import read_layout, refine
        from sdm_core.io import import_structurenet
        from sdm_core.io.meshes import load_labeled_mesh, load_part_folder
        from sdm_core.support import analyze_layout

        if self.kind == "layout":
            refine(read_layout(self.path), time_limit=5.0)
        elif self.kind == "structurenet":
            import_structurenet(self.path, category="chair")
        elif self.kind == "partfolder":
            analyze_layout(load_part_folder(self.path, category="chair"), category="chair")
        elif self.kind == "obj":
            analyze_layout(load_labeled_mesh(self.path))
        elif self.kind == "edit":
            from sdm_core._json import read_json_file
            from sdm_core.editing import ShapeEditor, StructuredShape

            script = read_json_file(self.script, what="edit script")
            editor = ShapeEditor(StructuredShape.read(self.path))
            for op in script if isinstance(script, list) else [script]:
                editor.apply(op)
        else:
            from sdm_core.io.shape_folder import read_shape_folder

            layout, _ = read_shape_folder(self.path)
            refine(layout, time_limit=5.0)

    def outside(self) -> list[str]:
        """Files that appeared in the sandbox outside ``out/``."""
        new = _files(self.root) - self._before
        return sorted(str(p.relative_to(self.root)) for p in new if self.out not in p.parents)


def run_api(case: Case) -> Outcome:
    from sdm_core.exceptions import SdmError

    started = time.perf_counter()
    error, answer = "", "result"
    try:
        case.api()
    except SdmError:
        answer = "SdmError"
    except Exception as err:  # noqa: BLE001 - anything else is what the fuzzing looks for
        error, answer = f"{type(err).__name__}: {err}"[:300], "traceback"
    return Outcome(case.kind, case.seed, "api", not error, error, None, time.perf_counter() - started, case.outside(),
                   answer)


def run_cli(case: Case) -> list[Outcome]:
    from sdm_core.cli.main import main

    out = []
    for args in case.cli_args():
        started = time.perf_counter()
        error, code = "", None
        sink = io.StringIO()
        try:
            with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                code = main(args)
        except SystemExit as exc:  # argparse's usage errors exit 2: a message, not a traceback
            code = exc.code if isinstance(exc.code, int) else 2
        except Exception as err:  # noqa: BLE001
            error = f"{type(err).__name__}: {err}"[:300]
        ok = not error and code in (0, 1, 2, 3, 4)
        out.append(Outcome(case.kind, case.seed, f"cli {args[0]}", ok, error, code, time.perf_counter() - started,
                           case.outside()))
    return out


def fixtures(root: Path) -> dict:
    """The valid inputs every case mutates (built once per run)."""
    from sdm_core.datasets import make_shape
    from sdm_core.io.shape_folder import write_shape_folder

    mug = make_shape("mug", 1, variant="handle")
    folder = root / "shape_fixture"
    write_shape_folder(folder, mug.layout, [(p.name, p.label, p.mesh) for p in mug.shape.parts], preview=False)
    return {"layouts": layout_documents(), "structurenet": json.loads(DATA.read_text()), "obj": labeled_obj(),
            "shape_folder": folder, "shape_names": list(mug.layout.names)}
