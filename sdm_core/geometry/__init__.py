"""Geometry of parts: the template box, non-rigid registration, deformation features, reconstruction.

Every part is a deformed copy of one closed box mesh (:func:`get_template`), registered onto the part
(:func:`register_part`), described by nine numbers per vertex (:func:`extract_features`) and rebuilt from
them by one Laplacian solve with a solver built once per template (:func:`reconstruct`).
"""

from .chamfer import chamfer_distance, sample_surface
from .features import (
           N_FEATURES,
           deformation_gradients,
           extract_features,
           features_to_gradients,
           polar_decompose,
)
from .reconstruction import carry_mesh, map_between_boxes, place_in_box, reconstruct
from .registration import Registration, RegistrationConfig, flipped_share, register_part, register_parts
from .template import RESOLUTIONS, Template, get_template, parse_resolution

__all__ = ["N_FEATURES", "RESOLUTIONS", "Registration", "RegistrationConfig", "Template", "carry_mesh", "chamfer_distance",
           "deformation_gradients", "extract_features", "features_to_gradients", "flipped_share", "get_template",
           "map_between_boxes", "parse_resolution", "place_in_box", "polar_decompose", "reconstruct",
           "register_part", "register_parts", "sample_surface"]
