"""sdm_core: SDM-NET (Gao et al. 2019) as a library.

Structure analysis, exact mixed-integer refinement of part boxes, and structured deformable mesh
generation. Importing this package loads neither torch nor any solver; heavier subpackages load on use.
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
    "RefinementFailedError",
    "SdmError",
    "SolverTimeout",
    "Support",
    "SupportKind",
    "SupportRule",
    "Symmetry",
    "builtin_categories",
    "get_category",
    "import_structurenet",
    "load_category",
    "read_layout",
    "write_layout",
]
