"""Package-level behaviour: lazy imports, the error tree, the public namespace."""

import subprocess
import sys

import pytest

import sdm_core
from sdm_core import exceptions as ex

HEAVY = ("torch", "pyscipopt", "casadi", "highspy", "gurobipy", "trimesh", "matplotlib", "networkx", "scipy")


def test_import_loads_neither_torch_nor_any_solver():
    code = ("import sys, sdm_core, sdm_core.io, sdm_core.datasets, sdm_core.categories; "
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(("error", "builtin"), [
    (ex.InvalidInputError, ValueError), (ex.LayoutError, ValueError), (ex.CategoryError, ValueError),
    (ex.MeshError, ValueError), (ex.BackendUnavailableError, ImportError),
    (ex.BackendCapabilityError, ValueError), (ex.RefinementFailedError, RuntimeError),
    (ex.InfeasibleError, RuntimeError), (ex.SolverTimeout, TimeoutError),
])
def test_every_error_is_an_sdm_error_and_its_builtin(error, builtin):
    assert issubclass(error, ex.SdmError) and issubclass(error, builtin)
    with pytest.raises(builtin, match="boom"):
        raise error("boom")


def test_public_names_exist():
    for name in sdm_core.__all__:
        assert hasattr(sdm_core, name), name
    assert sdm_core.__version__ == "0.1.0"
