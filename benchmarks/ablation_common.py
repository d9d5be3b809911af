"""Shared by the network ablations: each category's data and separate model, and the held-out sheet.

Every ablation runs on 40 procedural shapes of a category at 4.8K (the demo's data for chairs: same
sources, same cache key as `sdm demo`), 30 training and 10 held out, prepared under ``<root>/<category>``
if missing; the models go to ``<root>/models/<category>/<variant>`` and are resumed, so a second run
(or a second ablation) reuses what the first trained.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from sdm_core.datasets import load, prepare, procedural_sources
from sdm_core.datasets.preparation import PrepareConfig
from sdm_core.geometry import sample_surface
from sdm_core.io.preview import render_meshes_png

ROOT = Path("/tmp/sdm_ablation")
CATEGORIES = ("chair", "table")
PLURAL = {"chair": "chairs", "table": "tables"}


def add_arguments(parser, *, generated: bool = False, points: bool = False) -> None:
    """The options every ablation takes: where data and models live, and which categories run; with
    `generated` the count and seed of the latents decoded, with `points` the points per cloud."""
    parser.add_argument("--root", default=str(ROOT), help="data in <root>/<category>, models in <root>/models")
    parser.add_argument("--categories", nargs="+", default=list(CATEGORIES), choices=CATEGORIES)
    if generated:
        parser.add_argument("--shapes", type=int, default=64, help="latents decoded per category")
        parser.add_argument("--seed", type=int, default=7, help="seed of the latents")
    if points:
        parser.add_argument("--points", type=int, default=2048, help="points per cloud of the set metrics")


def cloud(meshes, points: int, seed: int) -> np.ndarray:
    """`points` surface samples of the union of `meshes` (seeded)."""
    return sample_surface(trimesh.util.concatenate(list(meshes)), points, seed=seed)[0]


def shape_clouds(shapes, points: int) -> list:
    """One cloud per decoded shape of `shapes` (``GeneratedShape``; those not ``ok`` are left out), the k-th
    seeded with 100 + k: the generated side of the set metrics."""
    return [cloud([m for _, _, m in s.parts], points, 100 + k)
            for k, s in enumerate(s for s in shapes if s.status == "ok")]


def data_clouds(dataset, points: int) -> list:
    """One cloud per shape of `dataset` (training, then held out): the reference set of the set metrics."""
    return [cloud([p.mesh for p in dataset.source_shape(i).parts], points, k)
            for k, i in enumerate(list(dataset.train.ids) + list(dataset.test.ids))]


def run_categories(run, args, header: list) -> tuple[list, list, list, list]:
    """Every category of ``args.categories`` through ``run(category, args) -> (rows, text, png, *more)``: the
    table (`header` first), the texts, the pictures' names as RESULTS.md cites them, and the rest."""
    rows, texts, pngs, more = list(header), [], [], []
    for category in args.categories:
        r, text, png, *rest = run(category, args)
        rows += r
        texts.append(text)
        pngs.append(f"`benchmarks/{png.name}`")
        more.append(rest)
    return rows, texts, pngs, more


def ablation_dataset(root, category: str = "chair"):
    """40 procedural shapes of `category` at 4.8K in ``<root>/<category>``, prepared if missing."""
    data = Path(root) / category
    if not (data / "manifest.json").exists():
        prepare(procedural_sources(category, 40, seed=0), data, config=PrepareConfig(resolution="4.8k"), workers=2)
    return load(data)


def model_dir(root, category: str, variant: str) -> Path:
    return Path(root) / "models" / category / variant


def separate_model(root, dataset):
    """The separate-training model of `dataset` with the demo schedule (trained if missing, else resumed)."""
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import DEMO

    category = dataset.manifest["category"]
    return SDMNet.load(train_separate(dataset, model_dir(root, category, "separate"), DEMO, resume=True))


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
