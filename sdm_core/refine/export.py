"""Write a refinement problem as .lp or .mps for other solvers (through SCIP's writers)."""

from __future__ import annotations

from os import PathLike
from pathlib import Path

from ..exceptions import BackendUnavailableError, InvalidInputError
from .problem import RefinementProblem

__all__ = ["export_problem", "EXPORT_FORMATS"]

EXPORT_FORMATS = (".lp", ".mps")


def export_problem(problem: RefinementProblem, path: str | PathLike) -> Path:
    """Write `problem` (the MIQP with its quadratic objective as one epigraph constraint, scaled like the
    `scip` backend: x 1e4 in normalized coordinates) to `path`; the suffix picks the format.

    Variables are ``x0 .. x{6n-1}`` (part ``i``: center then half size, normalized), then the binaries,
    then ``objective``. Writing is atomic (temporary file, then rename).

    Raises
    ------
    InvalidInputError
        For another suffix, or a problem whose equalities contradict each other.
    BackendUnavailableError
        Without the ``[scip]`` extra (SCIP writes the files).
    """
    path = Path(path)
    if path.suffix.lower() not in EXPORT_FORMATS:
        raise InvalidInputError(f"`path` must end in one of {', '.join(EXPORT_FORMATS)}; got {path.name!r}")
    import importlib.util

    from ._silence import silenced
    from .scip_model import build, model_data

    if importlib.util.find_spec("pyscipopt") is None:
        raise BackendUnavailableError("exporting .lp/.mps uses SCIP's writers, and pyscipopt is not installed: "
                                      "pip install 'sdm_core[scip]'")

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    with silenced():
        data = model_data(problem, start=False)
        model = build(data, separable=False)[0] if data is not None else None
        if model is None:
            raise InvalidInputError("the problem's equalities contradict each other (it is infeasible); there is "
                                    "no model to export")
        model.writeProblem(str(tmp))
    tmp.replace(path)
    return path
