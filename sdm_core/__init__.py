"""sdm_core: SDM-NET (Gao et al. 2019) as a library.

Structure analysis, exact mixed-integer refinement of part boxes, and structured deformable mesh
generation. Importing this package loads neither torch nor any solver; heavier subpackages load on use.

Layers, lowest first (a package imports only packages before it; tests/test_layers.py checks every
import of every module against this line):

    structures < categories < refine < support < geometry < io < metrics < datasets < bench < nets < editing < cli

The modules at the top (``exceptions``, ``_validation``, ``_json``, ``_extras``, ``_defaults``,
``_executors``) are below every layer; this file re-exports from the layers and is above them.
"""

from .categories import builtin_categories, get_category, load_category
from .exceptions import (
    BackendCapabilityError,
    BackendUnavailableError,
    CategoryError,
    InfeasibleError,
    InvalidInputError,
    LayoutError,
    MeshError,
    RefinementFailedError,
    SdmError,
    SolverTimeout,
)
from .io import import_structurenet, read_layout, write_layout
from .structures import (
    GROUND,
    Box,
    CategorySpec,
    EqualLength,
    Layout,
    Part,
    Support,
    SupportKind,
    SupportRule,
    Symmetry,
)

__version__ = "0.1.0"

_LAZY = {"refine": "sdm_core.refine", "refine_boxes": "sdm_core.refine.api", "refine_many": "sdm_core.refine.api",
         "RefineResult": "sdm_core.refine.result", "Status": "sdm_core.refine.result"}


def __getattr__(name):
    """Load the refinement on first use: ``sdm_core.refine(layout)`` works without an explicit import."""
    if name in _LAZY:
        import importlib

        module = importlib.import_module(_LAZY[name])
        return module if name == "refine" else getattr(module, name)
    raise AttributeError(f"module 'sdm_core' has no attribute {name!r}")

__all__ = [
    "GROUND",
    "BackendCapabilityError",
    "BackendUnavailableError",
    "Box",
    "CategoryError",
    "CategorySpec",
    "EqualLength",
    "InfeasibleError",
    "InvalidInputError",
    "Layout",
    "LayoutError",
    "MeshError",
    "Part",
    "RefineResult",
    "RefinementFailedError",
    "SdmError",
    "SolverTimeout",
    "Status",
    "Support",
    "SupportKind",
    "SupportRule",
    "Symmetry",
    "builtin_categories",
    "get_category",
    "import_structurenet",
    "load_category",
    "read_layout",
    "refine",
    "refine_boxes",
    "refine_many",
    "write_layout",
]
