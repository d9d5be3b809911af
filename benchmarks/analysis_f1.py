"""Support and symmetry F1 of the mesh analysis against known truth, on the procedural shape collections
of all seven categories (styled part meshes of their own connectivity: turned legs, curved backs, swept
wings, ...), whose generator knows the true support (with kinds) and symmetry pairs; plus, as a second
set, plain box meshes of the same layouts.

With ``--real DIR`` (e.g. ../shared/realdev: ``<category>/<id>/parts`` + ``truth.json``) it also
analyses real segmented shapes and scores them with that set's own scorer
(``DIR/../tools/score_analysis.py``: kind-aware support, side axes, symmetric pairs, equal-length
groups, micro-averaged per category), listing every miss (section "Structure analysis F1 on real
shapes").

Writes its tables to benchmarks/RESULTS.md (section "Structure analysis F1"). Run:
    .venv/bin/python benchmarks/analysis_f1.py [--shapes 40] [--real ../shared/realdev] [--real-only]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import trimesh
from refine_solvers import write_section

from sdm_core.categories import get_category
from sdm_core.datasets import CATEGORIES, make_shape
from sdm_core.structures import Shape
from sdm_core.support import analyze_support, detect_symmetric_pairs


def boxes_of(layout) -> Shape:
    meshes = []
    for part in layout.parts:
        mesh = trimesh.creation.box(extents=2 * part.half_size).subdivide()
        mesh.apply_translation(part.center)
        meshes.append((part.name, part.label, mesh))
    return Shape.from_meshes(meshes, category=layout.category)


def f1(truth: set, found: set) -> tuple[float, float, float]:
    tp = len(truth & found)
    precision = tp / len(found) if found else 1.0
    recall = tp / len(truth) if truth else 1.0
    return precision, recall, (2 * precision * recall / (precision + recall) if precision + recall else 0.0)


def measure(category: str, n: int, meshes: str):
    spec = get_category(category)
    truth_e, found_e, truth_k, found_k, truth_s, found_s = set(), set(), set(), set(), set(), set()
    misses = {}
    for seed in range(n):
        generated = make_shape(category, seed)
        layout = generated.layout
        shape = generated.shape if meshes == "styled" else boxes_of(layout)
        analysis = analyze_support(shape, category=spec)
        truth_e |= {(seed, e.supporter, e.supported) for e in layout.support}
        found_e |= {(seed, e.supporter, e.supported) for e in analysis.support}
        truth_k |= {(seed, e.supporter, e.supported, e.kind.value, e.axis_name) for e in layout.support}
        found_k |= {(seed, e.supporter, e.supported, e.kind.value, e.axis_name) for e in analysis.support}
        truth_s |= {(seed, frozenset(s.parts)) for s in layout.symmetry}
        found_s |= {(seed, frozenset(s.parts)) for s in detect_symmetric_pairs(shape, category=spec)}
    for kind, (t, f) in (("missed", (truth_e, found_e)), ("extra", (found_e, truth_e))):
        for _, a, b in t - f:
            misses[(kind, a, b)] = misses.get((kind, a, b), 0) + 1
    return f1(truth_e, found_e), f1(truth_k, found_k)[2], f1(truth_s, found_s), misses


REAL_MEASURES = (("support", "kind-aware support"), ("support+axis", "... and side axes"),
                 ("support-directed", "support direction"), ("symmetry", "symmetric pairs"),
                 ("equal_length", "equal-length groups"))


def real_misses(truth: dict, layout) -> list[str]:
    """Support edges missed, extra, of another kind or axis, and symmetric pairs / groups that differ."""
    optional = {frozenset(q["parts"]) for q in truth.get("support_optional", [])}
    alternatives = {(q["supporter"], q["supported"]): set(q["kinds"]) for q in truth.get("support_kind_alternatives", [])}
    want = {(e["supporter"], e["supported"]): (e["kind"], e.get("axis")) for e in truth["support"]
            if frozenset((e["supporter"], e["supported"])) not in optional}
    got = {(e.supporter, e.supported): (e.kind.value, e.axis) for e in layout.support
           if frozenset((e.supporter, e.supported)) not in optional}
    out = []
    for key, (kind, axis) in want.items():
        if key not in got:
            out.append(f"missed {key[0]} -> {key[1]} {kind}" + (" (found reversed)" if key[::-1] in got else ""))
        elif got[key][0] not in {kind} | alternatives.get(key, set()):
            out.append(f"{key[0]} -> {key[1]}: {got[key][0]} where the truth has {kind}")
        elif kind == "side" and got[key][0] == "side" and got[key][1] != axis:
            out.append(f"{key[0]} -> {key[1]}: side {got[key][1]} where the truth has side {axis}")
    out += [f"extra {a} -> {b} {k}" for (a, b), (k, _) in got.items() if (a, b) not in want and (b, a) not in want]
    pairs = {frozenset(s["parts"]) for s in truth["symmetry"]}
    found = {frozenset(s.parts) for s in layout.symmetry}
    out += [f"missed pair {' / '.join(sorted(p))}" for p in pairs - found]
    out += [f"extra pair {' / '.join(sorted(p))}" for p in found - pairs]
    groups = {(frozenset(g["parts"]), g["axis"]) for g in truth["equal_length"]}
    derived = {(frozenset(g.parts), g.axis) for g in layout.equal_length_groups()}
    out += [f"missed group {', '.join(sorted(g))} ({a})" for g, a in groups - derived]
    out += [f"extra group {', '.join(sorted(g))} ({a})" for g, a in derived - groups]
    return out


def measure_real(root: Path) -> str:
    """Analyse every shape of `root` with its category and score it with the set's own scorer."""
    from sdm_core.io import write_layout
    from sdm_core.io.meshes import load_shape
    from sdm_core.support import analyze_layout

    scorer = root.parent / "tools" / "score_analysis.py"
    truths = sorted(root.glob("*/*/truth.json"))
    times, misses = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for truth in truths:
            category, sid = truth.parent.parent.name, truth.parent.name
            shape = load_shape(truth.parent / "parts", category=category)
            t = time.perf_counter()
            layout = analyze_layout(shape, category=category)
            times.append(time.perf_counter() - t)
            (Path(tmp) / category).mkdir(exist_ok=True)
            write_layout(layout, Path(tmp) / category / f"{sid}.json")
            misses += [f"- {category}/{sid}: {m}" for m in real_misses(json.loads(truth.read_text()), layout)]
        out = Path(tmp) / "scores.json"
        printed = subprocess.run([sys.executable, str(scorer), tmp, "--truth", str(root), "--per-shape", "--json", str(out)],
                                 capture_output=True, text=True, check=True).stdout
        scores = json.loads(out.read_text())["scores"]
    cats = [c for c in ("chair", "table") if c in scores]
    lines = ["| measure | " + " | ".join(cats) + " | all |", "|---|" + "---:|" * (len(cats) + 1)]
    for key, label in REAL_MEASURES:
        lines.append(f"| {label} F1 | " + " | ".join(f"{scores[c][key]['f1']:.3f}" for c in cats)
                     + f" | {scores['overall'][key]['f1']:.3f} |")
    per_shape = printed.split("per shape", 1)[1] if "per shape" in printed else ""
    return (f"{len(truths)} shapes of `{root.name}`, analysed with their category (`analyze_layout`, "
            f"{1e3 * sorted(times)[len(times) // 2]:.0f} ms median per shape), scored by `{scorer.name}` of the set "
            "(micro-averaged per category):\n\n" + "\n".join(lines) +
            "\n\nPer shape (F1 of support / symmetry / equal-length):\n\n```\nper shape" + per_shape.rstrip() + "\n```\n"
            "\nEvery difference from the truth (kinds the truth lists as alternatives count as matches):\n\n"
            + ("\n".join(misses) or "- none") + "\n")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shapes", type=int, default=40, help="shapes per category (seeds 0..N-1)")
    parser.add_argument("--real", help="a folder of real shapes with truth (e.g. ../shared/realdev)")
    parser.add_argument("--real-only", action="store_true", help="only the real shapes")
    args = parser.parse_args(argv)
    if args.real:
        real = measure_real(Path(args.real).resolve())
        write_section("Structure analysis F1 on real shapes", f"`benchmarks/analysis_f1.py --real {args.real}`, "
                      f"{time.strftime('%Y-%m-%d')}. " + real)
        print(real)
        if args.real_only:
            return
    started = time.time()
    header = ["| category | meshes | shapes | support P | support R | support F1 | kind-aware F1 | symmetry P | "
              "symmetry R | symmetry F1 |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    rows, notes = list(header), []
    for category in CATEGORIES:
        for meshes in ("styled", "boxes"):
            (sp, sr, sf), kf, (yp, yr, yf), misses = measure(category, args.shapes, meshes)
            rows.append(f"| {category} | {meshes} | {args.shapes} | {sp:.3f} | {sr:.3f} | {sf:.3f} | {kf:.3f} | "
                        f"{yp:.3f} | {yr:.3f} | {yf:.3f} |")
            print(rows[-1], flush=True)
            if meshes == "styled" and misses:
                top = sorted(misses.items(), key=lambda kv: -kv[1])[:4]
                notes.append(f"- {category}: " + ", ".join(f"{k} {a}->{b} x{c}" for (k, a, b), c in top))
    body = (f"`benchmarks/analysis_f1.py --shapes {args.shapes}`, {time.strftime('%Y-%m-%d')}. The procedural "
            "shape collections (`sdm_core.datasets.make_shape`, seeds 0..N-1, structure and styles drawn per "
            "seed), analysed with the category's look-up table; truth = the generator's support edges "
            "(kind-aware: kind and axis must match too) and symmetry pairs. `styled`: the collection's own part "
            "meshes; `boxes`: box meshes of the same layouts.\n\n" + "\n".join(rows) +
            "\n\nMost frequent differences on the styled meshes (edges missed by the analysis, or found but not "
            "in the truth):\n\n" + "\n".join(notes) + f"\n\nTotal {time.time() - started:.0f} s.\n")
    write_section("Structure analysis F1", body)
    print(body)


if __name__ == "__main__":
    main()
