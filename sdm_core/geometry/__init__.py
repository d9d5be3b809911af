"""Geometry of parts: the template box, non-rigid registration, deformation features, reconstruction."""
