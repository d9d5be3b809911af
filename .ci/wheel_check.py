"""The light install of a pipeline author, checked from the built wheel (`make wheel-check`, CI).

Run by the interpreter of a fresh venv that holds the wheel and the base dependencies only (no extras):
a perturbed chair is refined through the `sdm` command and through the Python API, torch and trimesh
must not have been imported (nor be installed), and the features of missing extras must name them.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import tempfile
from pathlib import Path

HEAVY = ("torch", "trimesh", "manifold3d", "igl", "matplotlib", "pyscipopt", "casadi", "dask")


def fail(message: str) -> None:
    print(f"wheel check FAILED: {message}", file=sys.stderr)
    sys.exit(1)


def loaded_heavy() -> list[str]:
    return sorted({m.split(".")[0] for m in sys.modules} & set(HEAVY))


def main() -> None:
    import sdm_core

    if "site-packages" not in sdm_core.__file__:
        fail(f"sdm_core was imported from {sdm_core.__file__}, not from the installed wheel")
    installed = [m for m in HEAVY if importlib.util.find_spec(m) is not None]
    if installed:
        fail(f"the base install pulled in {installed}")
    from sdm_core.datasets import make_chair_layout, perturb

    work = Path(tempfile.mkdtemp(prefix="sdm-wheel-"))
    noisy = perturb(make_chair_layout(4, base="legs", arms=True, stretchers="h"), seed=1)
    src = sdm_core.write_layout(noisy, work / "chair.json")

    # the Python API
    result = sdm_core.refine(sdm_core.read_layout(src))
    if result.status.value != "optimal" or not result.max_violation_after < 1e-9 < result.max_violation_before:
        fail(f"API refinement: status {result.status.value}, violations {result.max_violation_before} -> "
             f"{result.max_violation_after}")
    boxes = sdm_core.refine_boxes([[0, 0.5, 0], [0, 1.2, 0]], [[0.1, 0.5, 0.1], [0.4, 0.1, 0.4]],
                                  supports=[("ground", 0, "below"), (0, 1, "below")])
    if boxes.status.value != "optimal":
        fail(f"refine_boxes: status {boxes.status.value}")
    if loaded_heavy():
        fail(f"the API refinement imported {loaded_heavy()}")

    # the command, through its console script
    sdm = Path(sys.executable).with_name("sdm")
    run = subprocess.run([str(sdm), "refine", str(src), "-o", str(work / "refined.json"), "--report",
                          str(work / "report.json")], capture_output=True, text=True)
    report = json.loads((work / "report.json").read_text()) if (work / "report.json").exists() else {}
    if run.returncode != 0 or report.get("status") != "optimal":
        fail(f"`sdm refine` exited {run.returncode} ({report.get('status')}): {run.stdout}{run.stderr}")
    if abs(report["objective"] - result.objective) > 1e-9 * max(1.0, result.objective):
        fail(f"`sdm refine` and the API disagree: {report['objective']} vs {result.objective}")
    probe = ("import sys; from sdm_core.cli.main import main; rc = main(sys.argv[1:]); "
             f"print(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r}))")
    run = subprocess.run([sys.executable, "-c", probe, "refine", str(src), "-o", str(work / "again.json")],
                         capture_output=True, text=True)
    if run.returncode != 0 or run.stdout.strip().splitlines()[-1] != "[]":
        fail(f"`sdm refine` imported heavy modules or failed: {run.stdout}{run.stderr}")

    # features of missing extras name their extra
    (work / "parts").mkdir()
    (work / "parts" / "seat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    expected = {
        ("refine", str(src), "--backend", "scip", "-o", str(work / "s.json")): "pip install 'sdm_core[scip]'",
        ("refine", str(src), "--export", str(work / "m.lp"), "-o", str(work / "e.json")): "'sdm_core[scip]'",
        ("train", str(work), "-o", str(work / "model")): "pip install 'sdm_core[nets]'",
        ("analyze", str(work / "parts"), "-o", str(work / "a.json")): "pip install 'sdm_core[geometry]'",
    }
    for args, needle in expected.items():
        run = subprocess.run([str(sdm), *args], capture_output=True, text=True)
        if run.returncode != 1 or needle not in run.stderr or "Traceback" in run.stderr:
            fail(f"`sdm {' '.join(args[:1])}` without its extra: exit {run.returncode}, {run.stderr.strip()!r}")
    try:
        import sdm_core.nets  # noqa: F401
    except sdm_core.exceptions.MissingDependencyError as err:
        if "pip install 'sdm_core[nets]'" not in str(err):
            fail(f"sdm_core.nets without torch: {err}")
    else:
        fail("sdm_core.nets imported without torch")
    print(f"wheel check passed: sdm_core {sdm_core.__version__} from {Path(sdm_core.__file__).parent}; "
          f"refined a perturbed chair (objective {result.objective:.6g}) through the API and `sdm refine`; "
          f"none of {', '.join(HEAVY)} installed or imported")


if __name__ == "__main__":
    main()
