"""Reconstruction of held-out shapes: encode, decode, and measure against the input meshes.

For each shape of a dataset split: its prepared arrays are encoded (:meth:`SDMNet.encode_arrays`),
decoded (refined, unless asked otherwise) and compared with the input shape in the dataset's canonical
frame (:meth:`Dataset.source_shape <sdm_core.datasets.Dataset.source_shape>`) by the bidirectional
Chamfer distance of :func:`~sdm_core.geometry.chamfer_distance` (the sum of the two mean squared
nearest-point distances, on seeded surface samples), over the whole shape and per part (parts matched by
slot). The registration's own error is reported beside it, since no network can be more faithful than
the registered template it learns from.
"""

from __future__ import annotations

import numpy as np

from .._extras import require

__all__ = ["reconstruction_errors", "summarize_reconstruction"]


def _union(meshes):
    trimesh = require("trimesh")

    return trimesh.util.concatenate(list(meshes))


def reconstruction_errors(net, dataset, *, split: str = "test", points: int = 4000, seed: int = 0,
                          refine: bool = True) -> list[dict]:
    """One row per shape of `split`: ``id``, ``status``, ``chamfer`` (whole shape), ``part_chamfer`` (mean
    over the parts present in both), ``registration_chamfer`` (the registered template parts against
    the input, the floor), ``parts_in``/``parts_out`` (slot names), ``violation_before``/``after``
    and ``refinement`` (its status; ``violation_after`` is None without a refined layout)."""
    from ..exceptions import InvalidInputError
    from ..geometry import chamfer_distance
    from ..support.representation import slot_names

    if split not in ("train", "test"):
        raise InvalidInputError(f"split must be 'train' or 'test'; got {split!r}")
    ids = list(getattr(dataset, split).ids)
    if not ids:
        return []
    names = slot_names(net.spec)
    arrays = [dataset.arrays(i) for i in ids]
    decoded = net.decode(net.encode_arrays(arrays), refine=refine)
    rows = []
    for sid, arr, shape in zip(ids, arrays, decoded):
        source = dataset.source_shape(sid)
        slot_of = {str(n): names[int(s)] for n, s in zip(arr["part_names"], arr["slots"]) if s >= 0}
        inputs = {slot_of[p.name]: p.mesh for p in source.parts if p.name in slot_of}
        registered = _union(net.template.mesh(v.astype(float)) for v in arr["vertices"])
        row = {"id": sid, "status": shape.status.value, "message": shape.message, "parts_in": sorted(inputs),
               "registration_chamfer": chamfer_distance(registered, _union(inputs.values()), points=points,
                                                        seed=seed)}
        if shape.status == "ok":
            outputs = {name: mesh for name, _, mesh in shape.parts}
            common = sorted(set(inputs) & set(outputs))
            row.update(parts_out=sorted(outputs),
                       chamfer=chamfer_distance(_union(outputs.values()), _union(inputs.values()), points=points,
                                                seed=seed),
                       part_chamfer=float(np.mean([chamfer_distance(outputs[k], inputs[k], points=points // 4,
                                                                    seed=seed) for k in common]))
                       if common else None)
            if shape.refinement is not None:
                result = shape.refinement
                row.update(refinement=result.status.value, violation_before=result.max_violation_before,
                           violation_after=result.max_violation_after if result.layout is not None else None)
        rows.append(row)
    return rows


def summarize_reconstruction(rows: list[dict]) -> dict:
    """Medians and means of :func:`reconstruction_errors` rows (over the shapes that decoded)."""
    ok = [r for r in rows if r["status"] == "ok"]

    def stats(key):
        values = [r[key] for r in ok if r.get(key) is not None and np.isfinite(r[key])]
        if not values:
            return None
        return {"median": float(np.median(values)), "mean": float(np.mean(values)), "max": float(np.max(values))}

    same = sum(r["parts_in"] == r["parts_out"] for r in ok)
    statuses = {}
    for r in ok:
        if "refinement" in r:
            statuses[r["refinement"]] = statuses.get(r["refinement"], 0) + 1
    return {"shapes": len(rows), "decoded": len(ok), "same_parts": same, "refinement": statuses, "chamfer": stats("chamfer"),
            "part_chamfer": stats("part_chamfer"), "registration_chamfer": stats("registration_chamfer"),
            "violation_before": stats("violation_before"), "violation_after": stats("violation_after")}
