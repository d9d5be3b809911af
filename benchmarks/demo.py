"""`sdm demo` end to end in a fresh output folder: wall time per stage, peak memory, and its figures.

Runs the command in a subprocess (as `make demo` does), then reads ``summary.json``. Writes the section
"Demo" of benchmarks/RESULTS.md. Run:
    .venv/bin/python benchmarks/demo.py [--out /tmp/sdm_demo_bench]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

from refine_solvers import write_section


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="/tmp/sdm_demo_bench", help="fresh output folder (deleted first)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    sdm = Path(sys.executable).with_name("sdm")
    started = time.perf_counter()
    run = subprocess.run([str(sdm), "demo", "-o", str(out)], capture_output=True, text=True)
    wall = time.perf_counter() - started
    if run.returncode != 0:
        print(run.stdout[-3000:], run.stderr[-3000:])
        return run.returncode
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    s = json.loads((out / "summary.json").read_text())
    rec, sec = s["reconstruction"], s["seconds"]
    gen = [g for g in s["generated"] if g["status"] == "ok"]
    lerp = [g for g in s["interpolation"] if g["status"] == "ok"]

    def worst(rows, key):
        values = [r[key] for r in rows if r.get(key) is not None]
        return f"{max(values):.3g}" if values else "-"

    def refined(rows):
        return sum(r.get("refinement") == "optimal" for r in rows)

    held = [r for r in rec["per_shape"] if r["status"] == "ok"]
    lines = [
        f"`benchmarks/demo.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores: `sdm demo` in a fresh folder "
        f"({s['prepared']} procedural {s['category']}s at {s['resolution']}, {s['train_shapes']} for training, "
        f"{s['held_out_shapes']} held out; schedule {s['schedule']['partvae_steps']} PartVAE / "
        f"{s['schedule']['spvae_steps']} SP-VAE steps, batches of {s['schedule']['batch_size']}).",
        "",
        "| stage | seconds |", "|---|---:|",
        *[f"| {k} | {v:.1f} |" for k, v in sec.items() if k != "total"],
        f"| **total (summary.json)** | **{sec['total']:.1f}** |",
        f"| wall time of the command (with interpreter start) | {wall:.1f} |",
        "",
        f"Peak memory of the command: {peak:.0f} MiB. Targets: under 10 minutes on 2 busy cores "
        f"({'met' if wall < 600 else 'not met'}), at most 6 minutes on an idle machine (issue 20: "
        f"{'met' if wall <= 360 else 'not met'}, {wall:.0f} s; a run is idle when nothing else runs beside it).",
        "",
        "| figure | value |", "|---|---:|",
        f"| held-out shapes decoded | {rec['decoded']} of {rec['shapes']} |",
        f"| held-out shapes decoded with exactly the input's parts | {rec['same_parts']} of {rec['shapes']} |",
        f"| held-out Chamfer distance, median (whole shape) | {rec['chamfer']['median']:.4g} |" if rec["chamfer"] else "",
        f"| held-out Chamfer distance, median per part | {rec['part_chamfer']['median']:.4g} |"
        if rec["part_chamfer"] else "",
        f"| registration floor (registered template parts against the input), median | "
        f"{rec['registration_chamfer']['median']:.4g} |",
        f"| held-out refinements optimal | {refined(held)} of {len(held)} |",
        f"| held-out largest violation before / after refinement | {worst(held, 'violation_before')} / "
        f"{worst(held, 'violation_after')} |",
        f"| generated shapes decoded | {len(gen)} of {len(s['generated'])} |",
        f"| generated refinements optimal | {refined(gen)} of {len(gen)} |",
        f"| generated largest violation before / after refinement | {worst(gen, 'violation_before')} / "
        f"{worst(gen, 'violation_after')} |",
        f"| interpolation steps decoded / refined optimal | {len(lerp)} / {refined(lerp)} of "
        f"{len(s['interpolation'])} |",
        f"| layouts stage: perturbed layouts refined optimal | {s['layouts']['optimal']} of "
        f"{s['layouts']['refined']} |",
        "",
        "Chamfer: the sum of the two mean squared nearest-point distances on 4000 surface samples, shapes "
        "in the canonical frame (unit bounding-box diagonal). The contact sheet `demo_out/index.png` "
        "(generated, interpolation, held-out inputs beside their reconstructions) is looked at after every "
        "run.",
    ]
    body = "\n".join(line for line in lines) + "\n"
    write_section("Demo", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
