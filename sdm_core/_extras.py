"""Optional dependencies: which pip extra brings each one, and the error that names it.

``pip install sdm_core`` gives the structures, sdm-layout and StructureNet I/O and the exact refiner;
meshes, previews, solvers other than the built-in ones and the networks come with extras
(``[geometry]``, ``[scip]``, ``[bonmin]``, ``[nets]``, ``[dask]``, ``[all]``). Library code imports an
optional package through :func:`require`, so a missing one is reported with the command that installs
it instead of a bare ``ModuleNotFoundError``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .exceptions import MissingDependencyError

__all__ = ["EXTRA_OF", "require"]

EXTRA_OF = {
    "trimesh": "geometry", "rtree": "geometry", "manifold3d": "geometry", "igl": "geometry",
    "matplotlib": "geometry", "tqdm": "geometry", "torch": "nets", "pyscipopt": "scip", "casadi": "bonmin",
    "dask": "dask", "distributed": "dask", "gurobipy": "gurobi",
}
"""Top-level import name -> the extra of ``setup.cfg`` that installs it."""


def require(module: str) -> ModuleType:
    """Import `module` (an optional dependency) or raise the error that names its extra.

    Raises
    ------
    MissingDependencyError
        When `module` (or its top-level package) is not installed; the message carries
        ``pip install 'sdm_core[EXTRA]'``. An ImportError raised *inside* an installed package (a broken
        install) propagates unchanged.

    Examples
    --------
    >>> require("numpy").__name__
    'numpy'
    """
    top = module.split(".")[0]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name is None or err.name.split(".")[0] != top:
            raise
        extra = EXTRA_OF.get(top)
        fix = f"pip install 'sdm_core[{extra}]'" if extra else f"pip install {top}"
        raise MissingDependencyError(f"the optional package {top!r} is not installed; "
                                     f"install it with: {fix}") from err
