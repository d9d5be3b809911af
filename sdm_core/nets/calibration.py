"""The latent calibration of generated shapes: decoded part latents mapped onto the training parts' moments.

The SP-VAE's decoder is trained to reproduce each training shape's part latents, and between the
training shapes it decodes something like their average. For prior draws the decoded part latents have
about half the training latents' spread (0.43-0.51 of their standard deviation per label, chairs and
tables at both schedules; benchmarks/RESULTS.md, "Generation quality"), so the PartVAEs decode parts near
their mean part: smooth, blob-like parts. The calibration maps each label's decoded part latents, one
dimension at a time, from the moments of the latents the SP-VAE decodes from a sampler's draws onto the
moments of the training parts' latents (``latent * scale + offset``). For posterior draws the map is
close to the identity (0.92-1.03 of the spread).

:meth:`SDMNet.generate <sdm_core.nets.model.SDMNet.generate>` calibrates by default; ``decode(z)`` of a
given latent (an encoded shape, an interpolation) does not. The training parts' latents are stored in the
model's ``posterior.npz`` by training (``part_latents``, ``part_filled``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..exceptions import CheckpointError

__all__ = ["CALIBRATION_DRAWS", "CALIBRATION_SEED", "MIN_DECODED", "SCALE_LIMITS", "calibration_table",
           "training_part_latents"]

CALIBRATION_DRAWS = 4096
"""SP-VAE latents per sampler whose decoded part latents give the decoded moments."""

CALIBRATION_SEED = 7919
"""The seed of those draws (fixed: a model's calibration does not depend on what it is asked to generate)."""

MIN_DECODED = 64
"""A label needs this many decoded parts among the draws (and two training parts) to be calibrated: a label
the draws rarely decode as existing has no spread to measure."""

SCALE_LIMITS = (0.1, 10.0)
"""Per-dimension scales are clipped to this range: a guard against a dimension the draws barely vary (the
scales of the chair and table models of "Generation quality" lie between 1.2 and 4.7 for prior draws and
between 0.8 and 1.3 for posterior draws)."""


def training_part_latents(path: Path, slots) -> dict:
    """label -> ``(count, d)`` PartVAE latents of the training shapes' parts stored in the posterior file at
    `path` (empty when the file or its part latents are missing: a model from before them)."""
    if not path.is_file():
        return {}
    try:
        with np.load(path) as data:
            if "part_latents" not in data.files:
                return {}
            latents, filled = np.asarray(data["part_latents"], np.float64), np.asarray(data["part_filled"], bool)
    except (OSError, ValueError, KeyError) as err:
        raise CheckpointError(f"{path} is damaged ({type(err).__name__}: {err}); write it again with "
                              "`SDMNet.write_posterior`") from None
    n = len(slots)
    if latents.ndim != 3 or latents.shape[1] != n or filled.shape != latents.shape[:2] \
            or not np.isfinite(latents).all():
        raise CheckpointError(f"{path} holds part latents {latents.shape} and a mask {filled.shape}; the model "
                              f"needs (N, {n}, d) finite latents and an (N, {n}) mask: write it again with "
                              "`SDMNet.write_posterior`")
    out = {}
    for s, (label, _) in enumerate(slots):
        out.setdefault(label, []).append(latents[filled[:, s], s])
    return {label: np.concatenate(parts) for label, parts in out.items()}


def calibration_table(trained: dict, reps: np.ndarray, exists: np.ndarray, slots, latent: slice) -> dict:
    """label -> ``(scale, offset)`` ``(d,)`` arrays mapping the part latents of `reps` ``(B, n_slots,
    width)`` in the slots `exists` ``(B, n_slots)`` marks onto the moments of `trained` (label -> training
    part latents). Labels with fewer than :data:`MIN_DECODED` decoded or two training parts are left out;
    a dimension whose decoded spread is below 1e-6 keeps the scale 1 (its mean is still moved)."""
    decoded = {}
    for s, (label, _) in enumerate(slots):
        decoded.setdefault(label, []).append(reps[exists[:, s], s][:, latent])
    table = {}
    for label, parts in trained.items():
        dec = np.concatenate(decoded[label]).astype(np.float64) if label in decoded else np.zeros((0, 0))
        if len(parts) < 2 or len(dec) < MIN_DECODED or dec.shape[1] != parts.shape[1]:
            continue
        spread = dec.std(axis=0)
        scale = np.divide(parts.std(axis=0), spread, out=np.ones_like(spread), where=spread > 1e-6)
        scale = np.clip(scale, *SCALE_LIMITS)
        table[label] = (scale, parts.mean(axis=0) - dec.mean(axis=0) * scale)
    return table
