"""The conformance check every backend passes (third-party backends can run it too).

`check_backend(backend)` solves hand-made problems with known answers through :func:`sdm_core.refine`
and raises AssertionError on the first wrong status, objective or box.
"""

from __future__ import annotations

import numpy as np

from ...structures import Box, Layout, Part, Support, Symmetry

__all__ = ["check_backend", "analytic_cases"]


def analytic_cases():
    """(name, layout, kwargs, expected objective) with optima derived by hand (the same under both
    formulations: the clean stack's supported part reaches 15 % of its half size into its base)."""
    alpha = 10.0
    # a box floating 0.1 above the floor: min dp^2 + alpha dq^2 s.t. dp - dq = -0.1
    floating = Layout([Part("a", "a", Box([0, 0.6, 0], [0.2, 0.5, 0.2]))], [Support("ground", "a")])
    yield "floating box", floating, {"ground_y": 0.0}, 0.01 * alpha / (1 + alpha)
    # two boxes mirrored across x = 0 but off by 0.1 in x: move both by 0.05
    a = Part("a", "a", Box([-0.4, 0, 0], [0.1, 0.1, 0.1]))
    b = Part("b", "b", Box([0.5, 0, 0], [0.1, 0.1, 0.1]))
    yield "mirror pair", Layout([a, b], symmetry=[Symmetry(("a", "b"), [1, 0, 0, 0])]), {}, 2 * 0.05**2
    # a clean stack: nothing to do
    base = Part("base", "base", Box([0, 0.5, 0], [0.5, 0.5, 0.5]))
    top = Part("top", "top", Box([0, 1.1 - 0.015, 0], [0.2, 0.1, 0.2]))
    yield "clean stack", Layout([base, top], [Support("ground", "base"), Support("base", "top")]), {}, 0.0


def _infeasible_layout() -> Layout:
    a = Part("a", "a", Box([-0.4, 0, 0], [0.1, 0.1, 0.1]))
    b = Part("b", "b", Box([0.5, 0, 0], [0.1, 0.1, 0.1]))
    return Layout([a, b], symmetry=[Symmetry(("a", "b"), [1, 0, 0, 0])],
                  fixed={"a": ["center"], "b": ["center"]})


def check_backend(backend) -> None:
    """Raise AssertionError unless `backend` (a SolverBackend) behaves as every backend must."""
    from ..api import refine
    from ..result import Status

    cases = [(f"{name} ({formulation})", layout, {**kwargs, "formulation": formulation}, expected)
             for name, layout, kwargs, expected in analytic_cases() for formulation in ("contact", "paper")]
    for name, layout, kwargs, expected in cases:
        result = refine(layout, backend=backend, **kwargs)
        assert result.status is Status.OPTIMAL, f"{name}: status {result.status.value} ({result.message})"
        assert abs(result.objective - expected) <= 1e-7 * max(expected, 1e-9) + 1e-12, \
            f"{name}: objective {result.objective!r}, expected {expected!r}"
        assert result.max_violation_after <= 1e-9 * layout.size, f"{name}: {result.violations_after}"
        assert result.layout.names == layout.names, f"{name}: part order changed"
    result = refine(_infeasible_layout(), backend=backend)
    assert result.status is Status.INFEASIBLE, f"infeasible input gave {result.status.value}"
    assert {r.family for r in result.conflict} == {"symmetry", "fixed"}, result.conflict
    # variable order: permuting the parts permutes the result
    layout = next(c for c in analytic_cases() if c[0] == "mirror pair")[1]
    swapped = Layout(layout.parts[::-1], symmetry=layout.symmetry)
    one, two = refine(layout, backend=backend), refine(swapped, backend=backend)
    assert np.allclose(one.layout.centers, two.layout.centers[::-1], atol=1e-9)
    # an absurd time limit is reported as such (or the solve was quick enough), never as an error
    result = refine(layout, backend=backend, time_limit=1e-9)
    assert result.status in (Status.TIME_LIMIT, Status.OPTIMAL), result.status
