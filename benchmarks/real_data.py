"""Real shapes into the networks: every shape of ../shared/realdev prepared beside procedural shapes of its
category, a model fitted at the demo schedule on both, and what happened to the real ones.

Per category: how many real shapes were used (refused ones with the reason), the slots the dataset
widened for them, the registration Chamfer per part type (the floor no network can beat: real parts
against procedural ones), the held-out reconstruction of the real shapes that fell in the test split,
and two pictures: every real shape beside its reconstruction, and shapes the model generates.
Writes RESULTS.md section "Real data: realdev prepared and fitted". Run:
    .venv/bin/python benchmarks/real_data.py
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc
from pathlib import Path

from refine_solvers import write_section

from sdm_core.datasets import load, prepare, procedural_sources
from sdm_core.datasets.preparation import PrepareConfig, ShapeSource
from sdm_core.io.preview import render_meshes_png

HERE = Path(__file__).resolve().parent
REALDEV = HERE.parent.parent / "shared" / "realdev"


def median(values) -> float:
    return statistics.median(values) if values else float("nan")


def run(category: str, args) -> tuple[list, str]:
    from sdm_core.nets.evaluation import reconstruction_errors, summarize_reconstruction
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import DEMO

    real = [ShapeSource(f"real_{p.name}", "path", path=str(p / "parts"))
            for p in sorted((Path(args.real) / category).iterdir()) if (p / "parts").is_dir()]
    sources = real + procedural_sources(category, args.procedural, seed=0)
    root = Path(args.root) / category
    t = time.perf_counter()
    report = prepare(sources, root / "data", config=PrepareConfig(category=category, resolution="4.8k"),
                     workers=2, progress=False)
    prepare_s = time.perf_counter() - t
    dataset = load(root / "data")
    manifest = dataset.manifest
    real_ids = [s.id for s in real]
    used = [i for i in real_ids if i not in report.failed]
    # registration floor per part type, real against procedural parts
    floors: dict = {}
    for sid in list(dataset.train.ids) + list(dataset.test.ids):
        record = dataset.record(sid)
        kind = "real" if sid in real_ids else "procedural"
        for name, label in zip(record["parts"], record["labels"]):
            floors.setdefault(label, {}).setdefault(kind, []).append(record["registration"][name]["chamfer_relative"])
    t = time.perf_counter()
    net = SDMNet.load(train_separate(dataset, root / "model", DEMO, resume=True, progress=False))
    train_s = time.perf_counter() - t
    rows = [r for r in reconstruction_errors(net, dataset, split="test") if r["id"] in real_ids]
    figures = summarize_reconstruction(rows) if rows else None
    # pictures: every real shape beside its reconstruction; generated shapes
    panels, titles = [], []
    arrays = [dataset.arrays(i) for i in used]
    decoded = net.decode(net.encode_arrays(arrays)) if arrays else []
    for sid, shape in zip(used, decoded):
        split = "held out" if sid in dataset.test.ids else "trained on"
        panels.append([p.mesh for p in dataset.source_shape(sid).parts])
        titles.append(f"{sid[5:]} ({split})")
        panels.append([m for _, _, m in shape.parts] if shape.status == "ok" else [])
        titles.append(f"reconstruction ({shape.status.value})")
    keep = [(p, t) for p, t in zip(panels, titles) if p]
    png = HERE / f"real_data_{category}.png"
    render_meshes_png([p for p, _ in keep], png, titles=[t for _, t in keep], columns=6)
    generated = [g for g in net.generate(12, seed=3) if g.status == "ok"]
    gen_png = HERE / f"real_data_{category}_generated.png"
    if generated:
        render_meshes_png([[m for _, _, m in g.parts] for g in generated], gen_png,
                          titles=[f"generated {k}" for k in range(len(generated))], columns=6)
    out = [f"| {category} | real shapes used | {len(used)} of {len(real_ids)} |",
           f"| {category} | procedural shapes beside them | {report.n_ok - len(used)} of {args.procedural} |",
           f"| {category} | slots widened for the real shapes | "
           f"{', '.join(f'{k} {a} -> {b}' for k, (a, b) in manifest['slots_widened'].items()) or 'none'} |",
           f"| {category} | real shapes held out / trained on | {sum(i in dataset.test.ids for i in used)} / "
           f"{sum(i in dataset.train.ids for i in used)} |"]
    if figures and figures.get("chamfer"):
        out.append(f"| {category} | held-out real shapes: Chamfer median (registration floor) | "
                   f"{figures['chamfer']['median']:.3g} ({figures['registration_chamfer']['median']:.3g}); "
                   f"{figures['same_parts']} of {figures['shapes']} with their parts |")
    out.append(f"| {category} | prepare / train time (s) | {prepare_s:.0f} / {train_s:.0f} |")
    floor_rows = [f"| {category} | {label} | {median(v.get('real', [])):.4f} ({len(v.get('real', []))}) | "
                  f"{median(v.get('procedural', [])):.4f} ({len(v.get('procedural', []))}) |"
                  for label, v in sorted(floors.items())]
    refused = [f"- {category}/{sid}: {reason}" for sid, reason in sorted(report.failed.items())]
    return out, floor_rows, refused, png, gen_png


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--real", default=str(REALDEV), help="folder of real shapes (<category>/<id>/parts)")
    parser.add_argument("--procedural", type=int, default=30, help="procedural shapes per category beside them")
    parser.add_argument("--root", default="/tmp/sdm_real", help="data and models (resumed on a re-run)")
    parser.add_argument("--categories", nargs="+", default=["chair", "table"])
    args = parser.parse_args(argv)
    started = time.time()
    tracemalloc.start()
    rows = ["| category | measure | value |", "|---|---|---:|"]
    floors = ["| category | part type | real: median relative Chamfer (parts) | procedural (parts) |",
              "|---|---|---:|---:|"]
    refused, pictures = [], []
    for category in args.categories:
        r, f, bad, png, gen_png = run(category, args)
        rows += r
        floors += f
        refused += bad
        pictures += [f"`benchmarks/{png.name}`", f"`benchmarks/{gen_png.name}`"]
        print("\n".join(r), flush=True)
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    body = (f"`benchmarks/real_data.py`, {time.strftime('%Y-%m-%d')}: every shape of `{Path(args.real).name}` "
            f"prepared (`sdm prepare` defaults: slots widened to the data) beside {args.procedural} procedural shapes "
            "of its category at 4.8K, a model fitted at the demo schedule on both (25 % held out at random).\n\n"
            + "\n".join(rows) + "\n\nRegistration floor per part type (relative Chamfer of the registered template "
            "box against the part, the error no network can go below):\n\n" + "\n".join(floors)
            + "\n\nRefused real shapes: " + ("\n\n" + "\n".join(refused) if refused else "none.")
            + f"\n\nPictures (looked at): {', '.join(pictures)}. Peak traced memory {peak:.0f} MiB. "
            f"Total {time.time() - started:.0f} s.\n")
    write_section("Real data: realdev prepared and fitted", body)
    print(body)


if __name__ == "__main__":
    main()
