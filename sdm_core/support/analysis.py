"""The whole structure analysis of labeled part meshes in one call: what `sdm analyze`, the preparation
of a training set and the editor of a part folder all run."""

from __future__ import annotations

from .._defaults import ANALYSIS
from ..structures import Box, Layout, Part, Shape

__all__ = ["analyze_layout", "analyze_shape"]


def analyze_layout(shape: Shape, *, category=None, tolerance: float = ANALYSIS.tolerance,
                   length_tolerance: float = ANALYSIS.length_tolerance) -> Layout:
    """The layout of `shape` (:func:`analyze_shape`'s layout): the parts' bounding boxes, the support
    relations, the mirrored pairs and the equal-length groups."""
    return analyze_shape(shape, category=category, tolerance=tolerance, length_tolerance=length_tolerance)[0]


def analyze_shape(shape: Shape, *, category=None, tolerance: float = ANALYSIS.tolerance,
                  length_tolerance: float = ANALYSIS.length_tolerance):
    """(layout, support analysis) of `shape`: the layout as :func:`analyze_layout` gives it and the
    :class:`~sdm_core.support.SupportAnalysis` behind it (contacts, broken relations). Always a pair.

    Parameters
    ----------
    shape : Shape
    category : CategorySpec or str, optional
        A spec or a built-in name. Checks labels and supplies the support look-up table and the partner table.
    tolerance : float, default 0.005
        Contact gap in units of the shape's diagonal.
    length_tolerance : float, default 0.05
        Relative length difference that splits an equal-length group.
    """
    from .._validation import check_open_interval
    from ..categories import as_category
    from .contacts import CONTACT_SAMPLES, SYMMETRY_SAMPLES, sample_counts, sample_parts, subsample
    from .equal_length import measured_equal_length_groups
    from .graph import analyze_support
    from .symmetry import detect_symmetric_pairs

    category = as_category(category)
    parts = [Part(p.name, p.label, Box(p.center, p.half_size)) for p in shape.parts]
    if category is not None:  # labels only: how many parts a label may have is the dataset's (slots)
        from ..structures import check_layout_labels

        check_layout_labels(Layout(parts), category, counts=False)
    length_tolerance = check_open_interval(length_tolerance, "length_tolerance", 0.0, 1.0)
    # one sampling: the symmetry scores need it dense, the contacts take the first CONTACT_SAMPLES of it
    samples = sample_parts(shape, budget=SYMMETRY_SAMPLES)
    anchors = category.anchors if category is not None else ("ground",)
    analysis = analyze_support(shape, category=category, tolerance=tolerance,
                               ground="auto" if "ground" in anchors else None,
                               ceiling="auto" if "ceiling" in anchors else None,
                               samples=subsample(samples, sample_counts(shape, CONTACT_SAMPLES)))
    layout = Layout(parts, analysis.support, detect_symmetric_pairs(shape, category=category, samples=samples),
                    category=category.name if category is not None else None)
    layout = layout.replace(equal_length=measured_equal_length_groups(layout, tolerance=length_tolerance))
    return layout, analysis
