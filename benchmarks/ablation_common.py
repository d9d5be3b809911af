"""Shared by the network ablations: the demo's dataset (prepared if missing) and the held-out sheet."""

from __future__ import annotations

from pathlib import Path

from sdm_core.datasets import load, prepare, procedural_sources
from sdm_core.datasets.preparation import PrepareConfig
from sdm_core.io.preview import render_meshes_png


def demo_dataset(path):
    """The demo's data: 40 procedural chairs at 4.8K (the same cache key as `sdm demo`), prepared if missing."""
    data = Path(path)
    if not (data / "manifest.json").exists():
        prepare(procedural_sources("chair", 40, seed=0), data, config=PrepareConfig(resolution="4.8k"), workers=2)
    return load(data)


def held_out_sheet(dataset, nets: dict, png, count: int = 4):
    """A PNG: each of the first `count` held-out shapes beside every model's reconstruction of it."""
    ids = list(dataset.test.ids)[:count]
    arrays = [dataset.arrays(i) for i in ids]
    decoded = {name: net.decode(net.encode_arrays(arrays)) for name, net in nets.items()}
    panels, titles = [], []
    for k, sid in enumerate(ids):
        panels.append([p.mesh for p in dataset.source_shape(sid).parts])
        titles.append(f"{sid} (held out)")
        for name in nets:
            if decoded[name][k].status == "ok":
                panels.append([m for _, _, m in decoded[name][k].parts])
                titles.append(name)
    return render_meshes_png(panels, png, titles=titles, columns=1 + len(nets))
