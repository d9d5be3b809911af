"""Fixtures of the refinement tests: every registered backend, and random small layouts (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume
from hypothesis import strategies as st

from sdm_core.exceptions import BackendUnavailableError, LayoutError
from sdm_core.refine import get_backend, registered_backends
from sdm_core.refine.backends.base import _REGISTRY, require_all_backends
from sdm_core.structures import Box, Layout, Part, Support, Symmetry

TEST_EXTRAS = frozenset({"", "scip", "bonmin"})
"""Extras whose backends the test environment (``[all,dev]``) must have; gurobi is never required."""


def backend_or_skip(name: str):
    """The backend `name`; missing, a skip with the pip command, or in CI a failure for the extras the test
    environment must have."""
    try:
        return get_backend(name)
    except BackendUnavailableError as err:
        if require_all_backends() and _REGISTRY[name].extra in TEST_EXTRAS:
            raise  # a backend of the test environment's extras missing in CI is a failure
        pytest.skip(str(err))


@pytest.fixture(params=registered_backends())
def backend(request):
    return backend_or_skip(request.param)


@st.composite
def small_layouts(draw, max_parts: int = 5, max_edges: int = 6):
    """Random valid layouts of 2..max_parts boxes with support (all kinds), symmetry, fixed values."""
    n = draw(st.integers(2, max_parts))
    coord = st.floats(0.0, 1.0, allow_nan=False).map(lambda v: round(v, 3))
    size = st.floats(0.05, 0.4, allow_nan=False).map(lambda v: round(v, 3))
    centers = [[draw(coord) for _ in range(3)] for _ in range(n)]
    halves = [[draw(size) for _ in range(3)] for _ in range(n)]
    names = [f"p{k}" for k in range(n)]
    parts = [Part(names[k], "x", Box(centers[k], halves[k])) for k in range(n)]
    order = draw(st.permutations(range(n)))
    support = []
    for a in range(n):
        for b in range(a + 1, n):
            if len(support) < max_edges and draw(st.booleans()):
                kind = draw(st.sampled_from(["below", "below", "above", "side"]))
                axis = draw(st.sampled_from(["x", "z"])) if kind == "side" else None
                support.append(Support(names[order[a]], names[order[b]], kind, axis))
    for k in range(n):
        if draw(st.integers(0, 3)) == 0:
            support.append(Support("ground", names[k]))
    symmetry = []
    if n >= 3 and draw(st.booleans()):
        i, j = draw(st.sampled_from([(a, b) for a in range(n) for b in range(a + 1, n)]))
        symmetry.append(Symmetry((names[i], names[j]), [1.0, 0.0, 0.0, -round((centers[i][0] + centers[j][0]) / 2, 3)]))
    fixed = {}
    if draw(st.integers(0, 4)) == 0:
        fixed[names[draw(st.integers(0, n - 1))]] = [draw(st.sampled_from(["center", "half_size"]))]
    try:
        layout = Layout(parts, support, symmetry, fixed=fixed)
    except LayoutError:
        assume(False)
    return layout


def random_box_arrays(rng: np.random.Generator, n: int):
    return rng.uniform(0, 1, (n, 3)), rng.uniform(0.05, 0.3, (n, 3))
