"""Untrusted input at scale: 10,000+ generated bad inputs through the CLI and the API.

Each case (``tests/fuzzing.py``) is a seeded mutation of a valid input (a layout, a StructureNet file, a
part folder with its ``parts.json``, a labeled OBJ, an edit script, a shape folder's ``layout.json``)
in a sandbox of its own. It goes through the library calls a pipeline would make (an ``SdmError`` is a
clean answer, any other exception a failure) and through the ``sdm`` commands that read it, run
in-process (an exception escaping ``main`` is a traceback). A sample also runs as real ``sdm``
processes, whose stderr must hold no "Traceback". Counted: cases, tracebacks (must be 0), writes outside
the case's output folder (must be 0), time per case (none past 10 s), exit codes, peak memory.

    .venv/bin/python benchmarks/fuzz.py                 # 1,700 cases per kind (10,200), ~8 min
    .venv/bin/python benchmarks/fuzz.py --per-kind 50   # a smoke run (no RESULTS.md update)
"""

from __future__ import annotations

import argparse
import collections
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from refine_solvers import write_section  # noqa: E402  (benchmarks/ is on sys.path when run)

from tests.fuzzing import KINDS, Case, fixtures, run_api, run_cli  # noqa: E402

LIMIT = 10.0  # seconds: no case may take longer


def _subprocess_sample(cases: list[Case]) -> tuple[int, int, list]:
    """Run each case's commands as real `sdm` processes; (runs, tracebacks, examples)."""
    sdm = Path(sys.executable).with_name("sdm")
    runs, tracebacks, examples = 0, 0, []
    for case in cases:
        for args in case.cli_args():
            done = subprocess.run([str(sdm), *args], capture_output=True, text=True, timeout=120)
            runs += 1
            if "Traceback" in done.stderr:
                tracebacks += 1
                examples.append((case.kind, case.seed, done.stderr.strip().splitlines()[-1][:200]))
    return runs, tracebacks, examples


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--per-kind", type=int, default=1700, help="cases per input kind (6 kinds)")
    parser.add_argument("--processes", type=int, default=12, help="cases per kind also run as `sdm` processes")
    parser.add_argument("--seed", type=int, default=0, help="first case seed")
    args = parser.parse_args(argv)
    sandbox = Path(tempfile.mkdtemp(prefix="sdm-fuzz-"))
    fx = fixtures(sandbox)
    started = time.perf_counter()
    outcomes, by_case, failures, sampled = [], {}, collections.Counter(), []
    for kind in KINDS:
        for k in range(args.per_kind):
            seed = args.seed + k
            case_dir = sandbox / f"{kind}-{seed}"
            t = time.perf_counter()
            case = Case(kind, seed, case_dir, fx)
            results = [run_api(case)] + run_cli(case)
            by_case[(kind, seed)] = time.perf_counter() - t
            outcomes += results
            for o in results:
                if not o.ok or o.outside:
                    failures[(o.kind, o.via, o.error[:160], tuple(o.outside))] += 1
            if k < args.processes:
                sampled.append(case)
            else:
                shutil.rmtree(case_dir, ignore_errors=True)
        done = sum(1 for key in by_case if key[0] == kind)
        print(f"{kind}: {done} cases, {time.perf_counter() - started:.0f} s, failures so far "
              f"{sum(failures.values())}", flush=True)
    runs, proc_tracebacks, proc_examples = _subprocess_sample(sampled)
    total = time.perf_counter() - started
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    shutil.rmtree(sandbox, ignore_errors=True)

    n_cases = len(by_case)
    tracebacks = sum(1 for o in outcomes if o.error)
    outside = sum(1 for o in outcomes if o.outside)
    slow = sum(1 for s in by_case.values() if s > LIMIT)
    lines = [f"{n_cases:,} generated bad inputs ({args.per_kind:,} per kind, seeds {args.seed}.."
             f"{args.seed + args.per_kind - 1}), each through the API and the `sdm` commands that read it "
             f"({len(outcomes):,} runs), in {total:.0f} s; {runs} runs of a sample as real `sdm` processes. "
             f"Peak memory {peak:.0f} MiB (the whole run, one process).", "",
             f"**Tracebacks: {tracebacks}** (API exceptions other than SdmError, or exceptions escaping the "
             f"command); in real processes: {proc_tracebacks} of {runs}. **Writes outside the output folder: "
             f"{outside}.** Cases past {LIMIT:.0f} s: {slow}.", "",
             "| input | cases | API: result | API: SdmError | commands | exit 0 | exit 1 | exit 2 | exit 3/4 | "
             "tracebacks | outside writes | median ms/case | max ms/case |",
             "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for kind in KINDS:
        mine = [o for o in outcomes if o.kind == kind]
        api = [o for o in mine if o.via == "api"]
        cli = [o for o in mine if o.via != "api"]
        codes = collections.Counter(o.exit_code for o in cli)
        times = [s * 1000 for key, s in by_case.items() if key[0] == kind]
        commands = ", ".join(sorted({o.via[4:] for o in cli}))
        answers = collections.Counter(o.answer for o in api)
        lines.append(f"| {kind} | {len(api):,} | {answers['result']:,} | {answers['SdmError']:,} | {commands} | "
                     f"{codes.get(0, 0):,} | "
                     f"{codes.get(1, 0):,} | {codes.get(2, 0):,} | {codes.get(3, 0) + codes.get(4, 0):,} | "
                     f"{sum(1 for o in mine if o.error)} | {sum(1 for o in mine if o.outside)} | "
                     f"{statistics.median(times):.0f} | {max(times):.0f} |")
    lines += ["", "API: a result, or an SdmError naming what is wrong (both clean answers); a traceback is "
              "anything else. Exit codes: 0 done, 1 bad input (a message), 2 usage, 3 infeasible, 4 time limit. "
              "Each case's time covers building it, the API calls and every command."]
    if failures:
        lines += ["", "Failures (first of each kind):", ""]
        lines += [f"- {kind} via {via}: {err or 'write outside'} {list(out) if out else ''} (x{n})"
                  for (kind, via, err, out), n in failures.most_common(20)]
    if proc_examples:
        lines += ["", "Tracebacks in real processes:", ""] + [f"- {k} seed {s}: {e}" for k, s, e in proc_examples]
    text = "\n".join(lines)
    print(text)
    if args.per_kind >= 1000:
        write_section("Fuzzing: untrusted input", text)
    return 0 if not (tracebacks or outside or proc_tracebacks or slow) else 1


if __name__ == "__main__":
    sys.exit(main())
