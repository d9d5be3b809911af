"""Structure analysis of part meshes: contacts (this slice); support graph, symmetry, equal-length
groups and the representation vector follow in the issue's next slices."""

from .contacts import Contact, detect_contacts, sample_parts

__all__ = ["Contact", "detect_contacts", "sample_parts"]
