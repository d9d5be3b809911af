"""Structure analysis of part meshes: contacts and the support graph (this slice); symmetry,
equal-length groups and the representation vector follow in the issue's next slices."""

from .contacts import Contact, detect_contacts, sample_parts
from .graph import SupportAnalysis, analyze_support

__all__ = ["Contact", "SupportAnalysis", "analyze_support", "detect_contacts", "sample_parts"]
