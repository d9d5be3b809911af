"""Structure analysis of part meshes: contacts, the support graph, symmetry (global plane and mirrored
pairs), equal-length groups, the representation vector and the depths of supports in a set of shapes."""

from .analysis import analyze_layout, analyze_shape
from .contacts import Contact, detect_contacts, sample_parts
from .depth import DepthRange, support_depths, with_depths
from .equal_length import measured_equal_length_groups
from .graph import SupportAnalysis, analyze_support
from .representation import (
    LATENT_DIM,
    VectorBlocks,
    decode_layout,
    encode_layout,
    slot_names,
    vector_blocks,
    vector_length,
)
from .symmetry import detect_global_symmetry, detect_symmetric_pairs

__all__ = ["LATENT_DIM", "Contact", "DepthRange", "SupportAnalysis", "analyze_layout", "analyze_shape", "analyze_support", "decode_layout", "detect_contacts",
           "detect_global_symmetry", "detect_symmetric_pairs",
           "encode_layout", "measured_equal_length_groups", "sample_parts", "slot_names", "VectorBlocks", "vector_blocks",
           "vector_length", "support_depths", "with_depths"]
