"""Training data size: the bench schedule's models trained on more procedural shapes, the rest unchanged.

Issue 20 asks what limits the generated shapes; "Quality ladder" found it is the part geometry between
the training latents, and that the bench data (120 shapes, 90 trained on) already scores better than the
demo's 40. This study measures that lever directly: for each size of `--sizes`, chairs and tables are
prepared (seeds 0 on, 75 % trained on, 25 % held out; the smaller sets are prefixes of the larger ones),
trained at the ``bench`` schedule (:data:`sdm_core.nets.training.BENCH`: the same steps and batches for
every size, so a larger set is seen fewer times), and measured exactly as ``generation_quality.py``
measures them (its ``measure``: both samplers, the same reference of 64 shapes never trained on, the
same latent seed). Data and models are cached under ``--root``; contact sheets are
``benchmarks/generation_quality_<category>_bench_<n>.png`` (``..._bench.png`` at ``BENCH_SHAPES``).

Writes the section "Training data size" of RESULTS.md. Run:
    .venv/bin/python benchmarks/data_size.py [--sizes 120 360] [--categories chair table] [--partvae-steps 1500 3000]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import generation_quality as gq
from ablation_common import PLURAL
from refine_solvers import write_section


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=str(gq.ROOT), help="data and models (cached, shared with generation_quality.py)")
    parser.add_argument("--sizes", nargs="+", type=int, default=[120, 360], help="shapes per category (train + held out)")
    parser.add_argument("--categories", nargs="+", default=["chair", "table"], choices=["chair", "table"])
    parser.add_argument("--shapes", type=int, default=64, help="generated shapes per model")
    parser.add_argument("--reference", type=int, default=64, help="reference shapes per category")
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--seed", type=int, default=7, help="seed of the latents")
    parser.add_argument("--samplers", nargs="+", default=["prior", "posterior"], choices=["prior", "posterior"])
    parser.add_argument("--partvae-steps", nargs="+", type=int, default=[None],
                        help="PartVAE steps to train with (default: the bench schedule's); a model per value")
    parser.add_argument("--fresh", action="store_true", help="measure again what a previous run cached")
    parser.add_argument("--no-write", action="store_true", help="print, do not write RESULTS.md")
    args = parser.parse_args(argv)
    started = time.time()
    cache = Path(args.root) / "data_size"
    cache.mkdir(parents=True, exist_ok=True)
    results = []
    for category in args.categories:
        for n in args.sizes:
            for steps in args.partvae_steps:
                steps = steps or gq.schedule_of("bench").partvae_steps
                done = cache / f"{category}_{n}_pv{steps}.json"
                if done.is_file() and not args.fresh:  # measured before: the same model, seed and reference
                    continue
                run = argparse.Namespace(**{**vars(args), "bench_shapes": n, "partvae_steps": steps})
                measured = gq.measure(category, "bench", run)
                for r in measured:
                    r["partvae_steps"] = steps
                done.write_text(json.dumps(measured, indent=1))
                print(measured, flush=True)
    # the table: every run of these categories cached so far (this invocation's and earlier ones)
    for category in args.categories:
        runs = [json.loads(p.read_text()) for p in cache.glob(f"{category}_*_pv*.json")]
        for run in sorted(runs, key=lambda rs: (rs[0]["train_shapes"], rs[0]["partvae_steps"])):
            results += [r for r in run if r["sampler"] in args.samplers]
    rows = ["| category | shapes: trained on / held out | PartVAE steps | sampler | held-out exact part sets | MMD-CD | "
            "COV-CD | 1-NNA-CD | JSD | mean CD to the nearest training shape: generated / reference | stand | "
            "seconds: prepare / train |", "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        rows.append(f"| {PLURAL[r['category']]} | {r['train_shapes']} / {r['held_out']} | {r['partvae_steps']} | {r['sampler']} | "
                    f"{r['exact_parts']:.2f} | {r['mmd_cd']:.5f} | {r['cov_cd']:.3f} | {r['1nna_cd']:.3f} | "
                    f"{r['jsd']:.4f} | {r['nearest_train']:.5f} / {r['nearest_train_reference']:.5f} | "
                    f"{r['stand']:.0%} | {r['seconds']['prepare']:.0f} / {r['seconds']['train']:.0f} |")
    from sdm_core.nets.training import BENCH

    body = (f"`benchmarks/data_size.py`, {time.strftime('%Y-%m-%d')}, 2 CPU cores, 4.8K, the bench schedule "
            f"({BENCH.partvae_steps} PartVAE / {BENCH.spvae_steps} SP-VAE steps, batches of {BENCH.batch_size}) "
            "on 120 and more procedural shapes per category (every cached run); "
            f"{args.shapes} shapes generated per sampler (latent seed {args.seed}) against the {args.reference}-shape "
            f"reference of `generation_quality.py`; {args.points} points. Seconds to prepare are 0 where the data "
            "was cached.\n\n" + "\n".join(rows) + "\n\n" + gq.closing_line(results, started))
    if not args.no_write:
        write_section("Training data size", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
