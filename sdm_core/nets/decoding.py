"""Representation vectors into shapes: the per-shape half of :meth:`SDMNet.decode_vectors
<sdm_core.nets.model.SDMNet.decode_vectors>`, and what a decoded shape is.

For a batch of representation vectors (already checked and at most ``DECODE_BATCH`` long): each shape's
existence (the most probable valid structure, :func:`~sdm_core.support.representation.decoded_existence`),
one PartVAE pass per network over the batch (:meth:`SDMNet.decode_features
<sdm_core.nets.model.SDMNet.decode_features>`), one Laplacian reconstruction of every decoded part, then
per shape: the part boxes (the meshes' bounding boxes around the decoded centers), the layout, the exact
refinement under the training shapes' depth ranges (refined without them when they collapse a part or
admit no solution), and each part mesh moved and scaled into its refined box.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

from ..exceptions import LayoutError

__all__ = ["GeneratedShape", "GenerationStatus", "decode_shapes", "training_support_depths"]


class GenerationStatus(str, Enum):
    """Whether a decoded vector became a shape (a str: ``status == "ok"`` holds)."""

    OK = "ok"
    INVALID_STRUCTURE = "invalid_structure"  # the category's rules allow no structure for the decoded numbers
    NO_PARTS = "no_parts"  # no slot exists (or none has geometry)


@dataclass
class GeneratedShape:
    """One decoded shape: its layout (refined when asked), part meshes, and the refinement report.

    ``status`` is a :class:`GenerationStatus` (as refine's results have a ``Status``); ``message`` says why
    a shape that is not ``ok`` could not be made a layout.
    """

    layout: object | None
    parts: list  # (name, label, trimesh.Trimesh)
    refinement: object | None
    status: GenerationStatus = GenerationStatus.OK
    message: str = ""


def decode_shapes(net, reps: np.ndarray, vb, *, refine: bool = True, threshold: float = 0.5,
                  formulation: str = "contact", valid: bool = True, depths: bool = True) -> list[GeneratedShape]:
    """Shapes from the checked float32 representation vectors ``(B, n_slots, width)`` of `net` (an
    :class:`~sdm_core.nets.model.SDMNet`) whose blocks `vb` (a
    :class:`~sdm_core.support.representation.VectorBlocks`) describes; the options are
    :meth:`~sdm_core.nets.model.SDMNet.decode_vectors`' (which documents them and batches the vectors)."""
    from ..geometry import place_in_box, reconstruct
    from ..geometry.reconstruction import bounds
    from ..refine import Status
    from ..refine import refine as refine_layout
    from ..structures import Box
    from ..support import decode_layout, with_depths
    from ..support.representation import decoded_existence, slot_names

    n = net.spec.n_slots
    names = slot_names(net.spec)

    exists = np.zeros(reps.shape[:2], bool)
    invalid = {}
    for b in range(len(reps)):
        try:
            exists[b] = decoded_existence(reps[b], net.spec, threshold=threshold, valid=valid)
        except LayoutError as err:  # the category's rules allow no structure at all
            invalid[b] = str(err)
    keys, feats = net.decode_features(reps, exists)
    # the reconstruction takes (B, V, 9): a view of the channel-major (9, V, B) saves two transposing copies,
    # and float32 features are converted to float64 block by block inside it
    meshes = dict(zip(keys, reconstruct(feats.transpose(2, 1, 0), template=net.template))) if keys else {}
    out = []
    for b in range(len(reps)):
        if b in invalid:
            out.append(GeneratedShape(None, [], None, GenerationStatus.INVALID_STRUCTURE,
                                      f"invalid decoded structure: {invalid[b]}"))
            continue
        present = [s for s in range(n) if (b, s) in meshes]
        if not present:
            out.append(GeneratedShape(None, [], None, GenerationStatus.NO_PARTS,
                                      "no part exists in the decoded vector"))
            continue
        rep = reps[b].copy()
        rep[[s for s in range(n) if s not in present], vb.existence] = 0.0  # no geometry: no part
        half = np.ones((n, 3))
        for s in present:
            lo, hi = bounds(meshes[(b, s)])
            half[s] = np.maximum((hi - lo) / 2.0, 1e-6)
        try:
            layout = decode_layout(rep, net.spec, half_sizes=half, threshold=threshold, valid=valid,
                                   exists=np.isin(np.arange(n), present))
        except LayoutError as err:
            out.append(GeneratedShape(None, [], None, GenerationStatus.INVALID_STRUCTURE,
                                      f"invalid decoded structure: {err}"))
            continue
        message = ""
        result = None
        if refine:
            ranged = with_depths(layout, net.support_depths) if depths and formulation == "contact" else layout
            result = refine_layout(ranged, formulation=formulation)
            if ranged is not layout and _broken(result):
                # no training part has zero size: ranges that collapse a part (or admit no solution) are
                # not what the data shows for this decoded structure, if the layout refines without them
                plain = refine_layout(layout, formulation=formulation)
                if not _broken(plain):
                    what = "infeasible" if result.status is Status.INFEASIBLE else "collapse a part"
                    result = plain
                    message = f"the training shapes' support depths make this refinement {what}; refined without them"
        final = result.layout if result is not None and result.layout is not None else layout
        # the ranges are generation's prior, not part of the shape: its layout is free to be edited
        if any(e.depth for e in final.support):
            final = final.replace(support=[replace(e, depth=None) if e.depth else e for e in final.support])
        parts = []
        for s in present:
            name = names[s]
            part = final.part(name)
            box = Box(part.center, np.maximum(part.half_size, 1e-9))
            parts.append((name, part.label, net.template.mesh(place_in_box(meshes[(b, s)], box, fit="scale"))))
        out.append(GeneratedShape(final, parts, result, message=message))
    return out


def training_support_depths(dataset) -> dict:
    """:func:`~sdm_core.support.support_depths` of the analyzed layouts of `dataset`'s training shapes
    (what ``model.json`` keeps as ``support_depths``)."""
    from ..io import layout_from_dict
    from ..support import support_depths

    return support_depths(layout_from_dict(dataset.record(i)["layout"]) for i in dataset.train.ids)


def _broken(result) -> bool:
    """An infeasible refinement, or one that collapsed a part to zero size."""
    from ..refine import Status

    return result.status is Status.INFEASIBLE or (result.layout is not None and bool((result.layout.half_sizes <= 0).any()))
