import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import sdm_core
from sdm_core.cli.main import main
from sdm_core.datasets import make_chair_layout, make_stack_layout, make_table_layout, perturb
from sdm_core.exceptions import InfeasibleError, InvalidInputError, MeshError, SolverTimeout
from sdm_core.io import read_layout, write_layout
from sdm_core.refine import Status, build_problem, refine, refine_boxes, refine_many
from sdm_core.refine.apply import apply_refinement
from sdm_core.refine.backends.base import _REGISTRY
from sdm_core.refine.backends.testing import _infeasible_layout
from sdm_core.refine.export import export_problem
from tests.deps import need


def test_top_level_refine_is_callable_and_a_package():
    layout = perturb(make_chair_layout(3), 3)
    result = sdm_core.refine(layout)
    assert result.status is Status.OPTIMAL and sdm_core.refine.refine_boxes is refine_boxes
    assert result.layout.names == layout.names and result.layout.support == layout.support
    assert result.layout.extra == layout.extra  # the document is preserved
    assert result.total_time >= result.solve_time > 0 and result.backend == "disjunctive"
    report = result.report()
    assert json.loads(json.dumps(report))["status"] == "optimal"
    assert set(report["violations_after"]) == {"symmetry", "equal_length", "support", "ground", "containment",
                                              "stable", "fixed"}
    assert all(v in ("supporter_inside", "supported_inside", "both") for v in report["branch"].values())


def test_result_reports_bound_and_gap_and_branches():
    layout = perturb(make_table_layout(1, base="legs", stretchers="none"), 1)
    result = refine(layout, formulation="paper")
    assert result.gap == 0.0 and result.bound == pytest.approx(result.objective, rel=1e-9)
    assert result.max_violation_before > 1e-3 > 1e-9 > result.max_violation_after
    assert len(result.branch) == 4 and result.nodes >= 1
    contact = refine(layout)  # no disjunctions: nothing to branch on
    assert contact.status is Status.OPTIMAL and contact.branch == {} and contact.gap == 0.0


def test_strict_raises_the_matching_errors():
    with pytest.raises(InfeasibleError, match=r"these relations cannot hold together: .*fixed a.center"):
        refine(_infeasible_layout(), strict=True)
    with pytest.raises(SolverTimeout, match=r"reached the time limit"):
        refine(perturb(make_stack_layout(1, n_parts=30), 1), time_limit=1e-9, strict=True)
    with pytest.raises(InvalidInputError, match=r"`time_limit` must be a float in the range \(0, inf\)"):
        refine(make_chair_layout(0), time_limit=0)


def test_refine_boxes_array_interface():
    result = refine_boxes([[0, 0.5, 0], [0.02, 1.2, 0.01]], [[0.1, 0.5, 0.1], [0.4, 0.1, 0.4]],
                          supports=[("ground", 0, "below"), (0, 1, "below")], labels=["leg", "top"])
    assert result.status is Status.OPTIMAL and result.layout.names == ("p0", "p1")
    c, h = result.layout.centers, result.layout.half_sizes
    depth = (c[0, 1] + h[0, 1]) - (c[1, 1] - h[1, 1])
    assert depth == pytest.approx(0.0, abs=1e-9)  # contact: the gap of 0.1 closes to touching
    paper = refine_boxes([[0, 0.5, 0], [0.02, 1.2, 0.01]], [[0.1, 0.5, 0.1], [0.4, 0.1, 0.4]],
                         supports=[("ground", 0, "below"), (0, 1, "below")], formulation="paper")
    c, h = paper.layout.centers, paper.layout.half_sizes
    depth = (c[0, 1] + h[0, 1]) - (c[1, 1] - h[1, 1])
    assert 0.1 * h[1, 1] - 1e-9 <= depth <= 0.2 * h[1, 1] + 1e-9
    mirrored = refine_boxes([[-0.4, 0, 0], [0.5, 0, 0]], [[0.1] * 3] * 2, symmetries=[(0, 1, [1, 0, 0, 0])],
                            fixed={0: ["center"]})
    assert np.allclose(mirrored.layout.centers, [[-0.4, 0, 0], [0.4, 0, 0]])
    grouped = refine_boxes([[0, 1, 0], [1, 1.1, 0]], [[0.1, 1, 0.1], [0.1, 1.1, 0.1]],
                           equal_length=[([0, 1], "y")])
    assert grouped.layout.half_sizes[0, 1] == pytest.approx(grouped.layout.half_sizes[1, 1])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"supports": [(0, 5, "below")]}, r"`supports\[0\]\[1\]` must be a part index in \[0, 2\) or 'ground'; got 5"),
    ({"supports": [(0,)]}, r"`supports\[0\]` must be \(i, j, kind\) or \(i, j, kind, axis\)"),
    ({"symmetries": [(0, 1)]}, r"`symmetries\[0\]` must be \(i, j, plane\)"),
    ({"labels": ["a"]}, r"`labels` must have one entry per part \(2\); got 1"),
    ({"fixed": {True: ["center"]}}, r"`fixed` must be a part index"),
])
def test_refine_boxes_errors(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        refine_boxes([[0, 0, 0], [1, 1, 1]], [[0.1] * 3] * 2, **kwargs)
    with pytest.raises(InvalidInputError, match=r"`half_sizes` must have shape \(2, 3\)"):
        refine_boxes([[0, 0, 0], [1, 1, 1]], [[0.1] * 3])


def test_refine_many_matches_refine_in_order():
    layouts = [perturb(make_chair_layout(s), s) for s in range(6)]
    serial = [refine(lay).objective for lay in layouts]
    parallel = refine_many(layouts, workers=2, chunksize=2)
    assert [r.objective for r in parallel] == pytest.approx(serial, rel=1e-12)
    assert [r.layout.names for r in parallel] == [lay.names for lay in layouts]
    for one, many, layout in zip(layouts, parallel, layouts):
        assert many.input_layout is layout and many.status is Status.OPTIMAL
        assert np.array_equal(many.layout.half_sizes, refine(one).layout.half_sizes)
    infeasible = refine_many([layouts[0], _infeasible_layout(), layouts[1]], workers=2, chunksize=1)
    assert [r.status for r in infeasible] == [Status.OPTIMAL, Status.INFEASIBLE, Status.OPTIMAL]
    assert infeasible[1].layout is None and infeasible[1].conflict
    with pytest.raises(InvalidInputError, match=r"`workers` must be an integer >= 1; got 0"):
        refine_many(layouts, workers=0)
    with pytest.raises(InvalidInputError, match=r"`chunksize` must be an integer >= 1; got 0"):
        refine_many(layouts, workers=2, chunksize=0)
    with pytest.raises(InvalidInputError, match=r"`strict` must be False in refine_many"):
        refine_many(layouts, strict=True)


def test_apply_refinement_scales_then_moves_meshes():
    trimesh = need("trimesh")
    layout = perturb(make_chair_layout(0, base="legs", arms=False, stretchers="none"), 0)
    result = refine(layout)
    meshes = {}
    for part in layout.parts:
        box = trimesh.creation.box(extents=2 * part.half_size)
        box.apply_translation(part.center)
        meshes[part.name] = box
    moved = apply_refinement(meshes, result)
    for i, part in enumerate(result.layout.parts):
        lo, hi = moved[part.name].bounds
        assert np.allclose((lo + hi) / 2, part.center) and np.allclose((hi - lo) / 2, part.half_size)
        assert np.allclose(meshes[part.name].bounds, [layout.parts[i].box.lower, layout.parts[i].box.upper])
    arrays = apply_refinement({"seat": meshes["seat"].vertices}, result)
    assert np.allclose(arrays["seat"], moved["seat"].vertices)
    with pytest.raises(MeshError, match=r"mesh 'lamp' names no part of the layout"):
        apply_refinement({"lamp": meshes["seat"]}, result)
    with pytest.raises(MeshError, match=r"mesh 'seat' must be a trimesh or a finite \(n, 3\) vertex array"):
        apply_refinement({"seat": np.zeros((3, 2))}, result)
    with pytest.raises(InvalidInputError, match=r"`result` has no refined layout \(status 'infeasible'\)"):
        apply_refinement({}, refine(_infeasible_layout()))


def test_export_lp_and_mps(tmp_path):
    layout = perturb(make_table_layout(0, base="legs", stretchers="none"), 0)
    contact = export_problem(build_problem(layout), tmp_path / "qp.lp").read_text()
    assert [line for line in contact.splitlines() if line and not line.startswith((" ", "\\"))] == \
        ["Minimize", "Subject to", "Bounds", "End"]  # the contact formulation is a QP
    problem = build_problem(layout, formulation="paper")
    lp = export_problem(problem, tmp_path / "model.lp").read_text()
    sections = [line for line in lp.splitlines() if line and not line.startswith((" ", "\\"))]
    assert sections == ["Minimize", "Subject to", "Bounds", "Binaries", "End"]
    body = lp.split("Minimize\n", 1)[1]
    assert body.splitlines()[0].split() == ["Obj:", "+1", "objective"]
    binaries = lp.split("Binaries\n", 1)[1].split("End")[0].split()
    n_cont = problem.n_continuous
    assert binaries == [f"x{k}" for k in range(n_cont, n_cont + problem.n_binary)] and problem.n_binary == 8
    mps = export_problem(problem, tmp_path / "model.mps").read_text()
    assert [line.split()[0] for line in mps.splitlines() if line and not line[0].isspace() and line[0] != "*"] == [
        "NAME", "OBJSENSE", "ROWS", "COLUMNS", "RHS", "BOUNDS", "QCMATRIX", "ENDATA"]
    pyscipopt = need("pyscipopt")
    for name in ("model.lp", "model.mps"):  # both files read back as the same model (SCIP's own reader)
        back = pyscipopt.Model()
        back.hideOutput()
        back.readProblem(str(tmp_path / name))
        assert back.getNVars() == n_cont + problem.n_binary + 1 and back.getNBinVars() == problem.n_binary
    with pytest.raises(InvalidInputError, match=r"`path` must end in one of .lp, .mps; got 'model.nl'"):
        export_problem(problem, tmp_path / "model.nl")
    with pytest.raises(InvalidInputError, match=r"the problem's equalities contradict each other"):
        export_problem(build_problem(_infeasible_layout()), tmp_path / "bad.lp")


def test_export_without_scip_names_the_extra(tmp_path, monkeypatch):
    from sdm_core.exceptions import BackendUnavailableError

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyscipopt"
                        else real_find_spec(name, *a))
    problem = build_problem(make_chair_layout(0))
    with pytest.raises(BackendUnavailableError, match=r"exporting \.lp/\.mps uses SCIP's writers, and pyscipopt is "
                       r"not installed: pip install 'sdm_core\[scip\]'"):
        export_problem(problem, tmp_path / "model.lp")
    assert not list(tmp_path.iterdir())


def test_cli_refine_exit_codes(tmp_path, capsys):
    good = write_layout(perturb(make_chair_layout(2), 2), tmp_path / "in.json")
    out, report = tmp_path / "out.json", tmp_path / "report.json"
    assert main(["refine", str(good), "-o", str(out), "--report", str(report), "--export", str(tmp_path / "m.lp")]) == 0
    refined = read_layout(out)
    assert refined.extra["refinement"]["status"] == "optimal" and refined.extra["procedural"]
    for key in ("backend", "status", "objective", "bound", "gap", "solve_time", "total_time", "violations_before",
                "violations_after", "branch"):
        assert key in refined.extra["refinement"]
    assert json.loads(report.read_text())["status"] == "optimal" and (tmp_path / "m.lp").exists()
    text = capsys.readouterr().out
    assert "disjunctive: optimal" in text and f"wrote {out}" in text

    bad = write_layout(_infeasible_layout(), tmp_path / "bad.json")
    assert main(["refine", str(bad), "-o", str(tmp_path / "nope.json")]) == 3
    text = capsys.readouterr().out
    assert "infeasible; these relations cannot hold together:" in text and "fixed a.center" in text
    assert not (tmp_path / "nope.json").exists()

    slow = write_layout(perturb(make_stack_layout(2, n_parts=30), 2), tmp_path / "slow.json")
    assert main(["refine", str(slow), "-o", str(tmp_path / "slow_out.json"), "--time-limit", "1e-9"]) == 4
    assert "no solution" in capsys.readouterr().out

    assert main(["refine", "--list-backends"]) == 0
    listing = capsys.readouterr().out
    gurobi_installed = importlib.util.find_spec("gurobipy") is not None
    assert "disjunctive  yes" in listing and f"gurobi       {'yes' if gurobi_installed else 'no'}" in listing


def test_cli_unknown_or_missing_backend_is_an_error(tmp_path, capsys, monkeypatch):
    good = write_layout(make_chair_layout(0), tmp_path / "in.json")
    assert main(["refine", str(good), "--backend", "nonsense", "-o", str(tmp_path / "o.json")]) == 1
    assert "error: unknown backend 'nonsense'; registered:" in capsys.readouterr().err
    with monkeypatch.context() as patch:  # a registered backend whose package is absent (gurobi, say)
        patch.setattr(_REGISTRY["gurobi"], "is_available", classmethod(lambda cls: False))
        assert main(["refine", str(good), "--backend", "gurobi", "-o", str(tmp_path / "o.json")]) == 1
    assert "backend 'gurobi' needs gurobipy: pip install 'sdm_core[gurobi]'" in capsys.readouterr().err
    assert main(["refine"]) == 1 and main(["refine", str(good)]) == 1
    assert not (tmp_path / "o.json").exists()


def test_cli_bench_quick(capsys):
    assert main(["bench", "refine", "--backends", "disjunctive", "enumerate", "--families", "table",
                 "--sizes", "5", "--seeds", "2", "--repeats", "1"]) == 0
    table = capsys.readouterr().out
    assert "| table | 5 | perturbed | disjunctive | 2/2 |" in table and "relaxed (baseline)" in table


def test_cli_bench_takes_a_folder_of_real_layouts(tmp_path, capsys):
    real = tmp_path / "real"
    real.mkdir()
    for name in ("ChairNoArms3", "Table6"):
        (real / f"{name}.json").write_text((Path(__file__).parent / "data" / "real" / f"{name}.json").read_text())
    assert main(["bench", "refine", "--backends", "disjunctive", "--families", "airplane", "--seeds", "1",
                 "--repeats", "1", "--real", str(real)]) == 0
    table = capsys.readouterr().out
    assert "| real | each | clean | disjunctive | 2/2 |" in table and "| airplane | 8 | clean | disjunctive | 1/1 |" in table
    assert main(["bench", "refine", "--backends", "disjunctive", "--families", "airplane", "--real",
                 str(tmp_path / "none")]) == 1
    assert "`real` must be a folder of sdm-layout .json files" in capsys.readouterr().err


def test_cli_refines_many_files_in_one_process(tmp_path, capsys):
    src = tmp_path / "in"
    for k in range(3):
        write_layout(perturb(make_chair_layout(k), k), src / f"chair_{k}.json")
    write_layout(_infeasible_layout(), src / "contradiction.json")
    (src / "broken.json").write_text('{"format": "sdm-layout", "version": 1, "parts": []}')
    out = tmp_path / "out"
    assert main(["refine", str(src), "-o", str(out), "--workers", "2"]) == 1  # a bad file: exit 1, the rest done
    text = capsys.readouterr().out
    assert "5 inputs: 1 bad input, 1 infeasible, 3 optimal" in text and "broken.json         bad input:" in text
    summary = json.loads((out / "summary.json").read_text())
    rows = {Path(r["input"]).name: r for r in summary["files"]}
    assert summary["counts"] == {"optimal": 3, "infeasible": 1, "bad input": 1} and summary["workers"] == 2
    for k in range(3):
        alone = refine(perturb(make_chair_layout(k), k))
        refined = read_layout(out / f"chair_{k}.json")
        assert refined.extra["refinement"]["status"] == "optimal"
        assert np.allclose(refined.centers, alone.layout.centers, atol=1e-12)
        assert rows[f"chair_{k}.json"]["objective"] == pytest.approx(alone.objective, rel=1e-12)
        assert json.loads((out / f"chair_{k}.report.json").read_text())["status"] == "optimal"
    assert "fixed a.center" in rows["contradiction.json"]["message"] and not (out / "contradiction.json").exists()
    assert "`parts` must hold at least one part" in rows["broken.json"]["message"]
    # explicit files and a quoted glob; all optimal: exit 0
    assert main(["refine", str(src / "chair_0.json"), str(src / "chair_1.json"), "-o", str(tmp_path / "two")]) == 0
    assert sorted(p.name for p in (tmp_path / "two").iterdir() if not p.name.startswith(".")) == [
        "chair_0.json", "chair_0.report.json", "chair_1.json", "chair_1.report.json", "summary.json"]
    assert main(["refine", str(src / "chair_*.json"), "-o", str(tmp_path / "glob")]) == 0
    assert json.loads((tmp_path / "glob" / "summary.json").read_text())["counts"] == {"optimal": 3}
    assert main(["refine", str(src / "contradiction.json"), str(src / "chair_0.json"), "-o", str(tmp_path / "i")]) == 3
    capsys.readouterr()
    # usage errors
    (tmp_path / "other").mkdir()
    write_layout(make_chair_layout(0), tmp_path / "other" / "chair_0.json")
    cases = [
        ([str(src / "chair_0.json"), str(tmp_path / "other" / "chair_0.json"), "-o", str(tmp_path / "x")],
         "would both be written as chair_0.json"),
        ([str(src / "nothing_*.json"), "-o", str(tmp_path / "x")], "matches no file"),
        ([str(src), str(src), "--meshes", "-o", str(tmp_path / "x")], "--meshes refines one shape folder at a time"),
        ([str(src), str(src / "chair_0.json")], "many inputs need -o OUT_DIR"),
        ([str(src), "-o", str(src / "chair_0.json")], "is a file; many inputs are written into a folder"),
        ([str(src), "-o", str(tmp_path / "x"), "--workers", "0"], "--workers must be an integer >= 1; got 0"),
    ]
    for args, message in cases:
        assert main(["refine", *args]) == 1, args
        assert message in capsys.readouterr().err, message
    assert not (tmp_path / "x").exists()


def test_the_time_limit_covers_the_whole_call(monkeypatch):
    """What formulating takes is subtracted before the backend starts: the backend gets the rest."""
    import time

    import sdm_core.refine.api as api

    real_build = api.build_problem

    def slow_build(*args, **kwargs):
        time.sleep(0.3)
        return real_build(*args, **kwargs)

    given = []
    backend = _REGISTRY["disjunctive"]
    real_solve = backend.solve

    def recording_solve(self, problem, *, time_limit, options=None):
        given.append(time_limit)
        return real_solve(self, problem, time_limit=time_limit, options=options)

    monkeypatch.setattr(api, "build_problem", slow_build)
    monkeypatch.setattr(backend, "solve", recording_solve)
    result = refine(perturb(make_chair_layout(0), 0), time_limit=1.0)
    assert result.status is Status.OPTIMAL
    assert 0.1 <= given[0] <= 0.7


def test_the_conflict_search_stops_at_its_deadline_and_says_so(monkeypatch):
    """Past the deadline the deletion filter returns what it has not dropped (still infeasible, maybe not
    minimal); a test HiGHS cannot decide keeps its relation and also marks the result not minimal."""
    import time

    from sdm_core.refine import conflict

    chair = perturb(make_chair_layout(0, base="legs", arms=False, stretchers="none"), 0)
    h = chair.half_sizes.copy()
    h[chair.index("leg_front_left"), 1] *= 1.6  # a leg fixed far longer than the fixed seat allows
    layout = chair.with_boxes(chair.centers, h).replace(fixed={"seat": ["center", "half_size"],
                                                               "leg_front_left": ["half_size"]})
    problem = build_problem(layout)
    full, minimal = conflict.find_conflict(problem)
    assert minimal and full and len(full) < len(problem.relations)
    stopped, minimal = conflict.find_conflict(problem, deadline=time.perf_counter() - 1.0)
    assert not minimal and len(stopped) == len(problem.relations)  # stopped before dropping anything
    real = conflict.feasibility
    monkeypatch.setattr(conflict, "feasibility", lambda p, rel, **kw: None if len(rel) < len(p.relations)
                        else real(p, rel, **kw))
    undecided, minimal = conflict.find_conflict(problem)
    assert not minimal and len(undecided) == len(problem.relations)  # nothing dropped on an undecided test
    monkeypatch.setattr(conflict, "feasibility", lambda p, rel, **kw: None)
    assert conflict.find_conflict(problem) == ((), True)  # not proven infeasible: no conflict is claimed


def test_an_interrupted_conflict_search_is_reported_as_not_minimal(monkeypatch):
    from sdm_core.refine import finalize

    monkeypatch.setattr(finalize, "find_conflict", lambda problem, deadline=None: (problem.relations[:3], False))
    result = refine(_infeasible_layout())
    assert result.status is Status.INFEASIBLE
    assert "the time limit stopped the search: these cannot hold together, but a subset may not either" in \
        result.message


def test_refine_runs_with_one_blas_thread_and_restores_the_setting(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads():
        return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    seen = []
    backend = _REGISTRY["disjunctive"]
    real_solve = backend.solve

    def recording_solve(self, problem, **kwargs):
        seen.append(blas_threads())
        return real_solve(self, problem, **kwargs)

    monkeypatch.setattr(backend, "solve", recording_solve)
    refine(perturb(make_chair_layout(0), 0))  # loads scipy.linalg's own BLAS
    with threadpool_limits(2, user_api="blas"):
        before = blas_threads()
        assert refine(perturb(make_chair_layout(1), 1)).status is Status.OPTIMAL
        assert blas_threads() == before
    assert seen[-1] and set(seen[-1].values()) == {1}


@pytest.mark.parametrize("formulation", ["paper", "contact"])
def test_one_fixed_axis_holds_that_coordinate_only(formulation):
    """`fixed` may hold one axis of an attribute ("center.x"): that coordinate keeps its input value, the
    other two may move, and the optimum is no worse than with the whole attribute held."""
    from sdm_core.refine.violations import compute_violations

    layout = perturb(make_chair_layout(2), 2, strength=2.0)
    k = layout.names.index("seat")
    one = refine(layout.replace(fixed={"seat": ["center.x", "half_size.y"]}), formulation=formulation)
    whole = refine(layout.replace(fixed={"seat": ["center", "half_size"]}), formulation=formulation)
    free = refine(layout, formulation=formulation)
    assert one.status is whole.status is Status.OPTIMAL
    assert one.layout.centers[k, 0] == pytest.approx(layout.centers[k, 0], abs=1e-12)
    assert one.layout.half_sizes[k, 1] == pytest.approx(layout.half_sizes[k, 1], abs=1e-12)
    assert not np.allclose(one.layout.centers[k, 1:], layout.centers[k, 1:], atol=1e-6)  # y, z were free
    assert free.objective - 1e-12 <= one.objective <= whole.objective + 1e-12
    assert compute_violations(one.layout, reference=one.input_layout, formulation=formulation)["fixed"] < 1e-12
    described = {r.describe() for r in sdm_core.refine.build_problem(one.input_layout).relations}
    assert {"fixed seat.center.x", "fixed seat.half_size.y"} <= described
