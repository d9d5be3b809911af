"""PNG previews of layouts (boxes) and meshes, drawn in 3D with matplotlib (no display needed)."""

from __future__ import annotations

import io as _io
from collections.abc import Sequence
from os import PathLike
from pathlib import Path

import numpy as np

from .._extras import require
from ..exceptions import InvalidInputError
from ..structures import Layout
from ._atomic import atomic_write_bytes

__all__ = ["render_layouts_png", "render_meshes_png"]

# box corner index = 4*x + 2*y + z bits; faces as corner quadruples
_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


# our (x, y, z) with y up -> matplotlib's (X, Y, Z) with Z up, as a rotation (no mirror): X=x, Y=-z, Z=y
_TO_PLOT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _corners(center, half) -> np.ndarray:
    bits = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=float)
    return center + (2.0 * bits - 1.0) * half


def render_layouts_png(layouts: Sequence[Layout], path: str | PathLike, *, titles: Sequence[str] | None = None,
                       columns: int = 4, dpi: int = 90, draw_support: bool = False) -> Path:
    """Draw each layout's boxes (coloured by label, y up, seen from the front left) into one PNG sheet.

    Parameters
    ----------
    layouts : sequence of Layout
    path : path
        Written atomically.
    titles : sequence of str, optional
        One per layout; default: category and variant.
    columns : int, default=4
    dpi : int, default=90
    draw_support : bool, default=False
        Draw each support edge as a line from the supporter's center to the supported part's (ground
        edges from the part's bottom to the floor), the kind written at its middle.
    """
    layouts = list(layouts)
    if not layouts:
        raise InvalidInputError("`layouts` must hold at least one layout; got none")
    if titles is not None and len(titles) != len(layouts):
        raise InvalidInputError(f"`titles` must have one entry per layout ({len(layouts)}); got {len(titles)}")
    matplotlib = require("matplotlib")
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    cmap = matplotlib.colormaps["tab20"]

    def draw(ax, k):
        layout = layouts[k]
        labels = sorted({p.label for p in layout.parts})
        for part in layout.parts:
            corners = _corners(part.center, part.half_size) @ _TO_PLOT
            faces = [[corners[i] for i in face] for face in _FACES]
            colour = cmap(labels.index(part.label) % 20)
            ax.add_collection3d(Poly3DCollection(faces, facecolor=colour, edgecolor="k", linewidths=0.3,
                                                 alpha=0.25 if draw_support else 0.85))
        if draw_support:
            _draw_support(ax, layout)
        lo, hi = layout.bounds
        return lo, hi, titles[k] if titles is not None else _title(layout)

    return _render_sheet(len(layouts), path, columns=columns, dpi=dpi, draw=draw)


def _render_sheet(count: int, path, *, columns: int, dpi: int, draw) -> Path:
    """One PNG of `count` 3D panels; ``draw(ax, k)`` fills panel k and returns (lower, upper, title)."""
    matplotlib = require("matplotlib")

    matplotlib.use("Agg", force=False)
    plt = require("matplotlib.pyplot")

    columns = max(1, min(columns, count))
    rows = -(-count // columns)
    fig = plt.figure(figsize=(3.2 * columns, 3.2 * rows))
    try:
        for k in range(count):
            ax = fig.add_subplot(rows, columns, k + 1, projection="3d")
            lo, hi, title = draw(ax, k)
            mid, span = (lo + hi) / 2.0, float(np.max(hi - lo)) / 2.0
            ax.set_xlim(mid[0] - span, mid[0] + span)
            ax.set_ylim(-mid[2] - span, -mid[2] + span)
            ax.set_zlim(mid[1] - span, mid[1] + span)
            ax.view_init(elev=20, azim=-60)
            ax.set_box_aspect((1, 1, 1))
            ax.set_axis_off()
            if title:
                ax.set_title(title, fontsize=8)
        # fixed margins: the panels have no axes, only a title each; tight_layout drew the whole figure
        # once more to measure them (a third of the time of a mesh preview)
        fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=1.0 - 0.3 / (3.2 * rows), wspace=0.02,
                            hspace=0.3 / 3.2)
        buffer = _io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())


def render_meshes_png(panels: Sequence, path: str | PathLike, *, titles: Sequence[str] | None = None,
                      columns: int = 4, dpi: int = 90, max_faces: int = 40000,
                      support: Sequence[Layout | None] | None = None) -> Path:
    """Draw meshes shaded (y up, seen from the front left), one panel per entry, into one PNG sheet.

    Parameters
    ----------
    panels : sequence
        Each entry is a mesh (anything with ``vertices`` and ``faces``) or a sequence of meshes drawn
        together in distinct colours (e.g. the parts of a shape).
    path : path
        Written atomically.
    titles : sequence of str, optional
    columns : int, default=4
    dpi : int, default=90
    max_faces : int, default=40000
        Faces drawn per panel at most (matplotlib sorts polygons in Python): beyond it, closed meshes are
        simplified (manifold3d) to 0.2 % of the panel size, and what is still over is evenly subsampled.
    support : sequence of Layout or None, optional
        Per panel, a layout whose support edges are drawn over the meshes (as in `render_layouts_png`).
    """
    panels = [list(p) if isinstance(p, (list, tuple)) else [p] for p in panels]
    if support is not None and len(support) != len(panels):
        raise InvalidInputError(f"`support` must have one entry per panel ({len(panels)}); got {len(support)}")
    if not panels or any(not p for p in panels):
        raise InvalidInputError("`panels` must hold at least one mesh per panel; got an empty panel")
    if titles is not None and len(titles) != len(panels):
        raise InvalidInputError(f"`titles` must have one entry per panel ({len(panels)}); got {len(titles)}")
    matplotlib = require("matplotlib")
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    cmap = matplotlib.colormaps["tab10"]
    light = np.array([-0.4, 0.5, 0.75])
    light /= np.linalg.norm(light)

    def draw(ax, k):
        meshes = panels[k]
        lows = np.min([np.asarray(m.vertices).min(axis=0) for m in meshes], axis=0)
        highs = np.max([np.asarray(m.vertices).max(axis=0) for m in meshes], axis=0)
        tris = _drawable_triangles(meshes, max_faces, float(np.linalg.norm(highs - lows)))
        for index, tri in enumerate(tris):
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            shade = 0.35 + 0.65 * np.abs(n @ light)
            colours = np.clip(shade[:, None] * np.array(cmap(index % 10)[:3]), 0, 1)
            ax.add_collection3d(Poly3DCollection(tri @ _TO_PLOT, facecolors=colours, edgecolor="none",
                                                 alpha=0.45 if support is not None else 1.0))
        if support is not None and support[k] is not None:
            _draw_support(ax, support[k])
        return lows, highs, titles[k] if titles is not None else None

    return _render_sheet(len(panels), path, columns=columns, dpi=dpi, draw=draw)


def _drawable_triangles(meshes, max_faces: int, size: float) -> list:
    """Per mesh, the (m, 3, 3) triangles to draw: all of them when the panel is within `max_faces`;
    otherwise each closed mesh simplified by manifold3d to a tolerance of 0.2 % of the panel size (a flat
    side becomes two triangles, a curved one keeps what a picture can show);
    meshes manifold3d cannot read (open, non-manifold) and anything still over the budget are evenly
    subsampled."""
    arrays = [(np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)) for m in meshes]
    if sum(len(f) for _, f in arrays) > max_faces:
        manifold3d = require("manifold3d")

        simplified = []
        for v, f in arrays:
            try:
                solid = manifold3d.Manifold(manifold3d.Mesh(np.ascontiguousarray(v, dtype=np.float32),
                                                            np.ascontiguousarray(f, dtype=np.uint32)))
            except (RuntimeError, ValueError, TypeError):
                solid = None
            if solid is None or solid.status() != manifold3d.Error.NoError or solid.num_tri() == 0:
                simplified.append((v, f))
                continue
            out = solid.simplify(0.002 * size).to_mesh()
            simplified.append((np.asarray(out.vert_properties, dtype=float)[:, :3],
                               np.asarray(out.tri_verts, dtype=np.int64)))
        arrays = simplified
    keep = max(1, -(-sum(len(f) for _, f in arrays) // max_faces))
    return [v[f[::keep]] for v, f in arrays]


def _draw_support(ax, layout: Layout) -> None:
    floor = float(layout.bounds[0][1])
    for edge in layout.support:
        end = layout.part(edge.supported).center
        start = end * [1, 0, 1] + [0, floor, 0] if edge.supporter == "ground" else layout.part(edge.supporter).center
        a, b = start @ _TO_PLOT, end @ _TO_PLOT
        ax.plot(*zip(a, b), color="crimson", linewidth=1.6, zorder=10)
        mid = (a + b) / 2.0
        ax.text(*mid, edge.kind.value[0], fontsize=6)


def _title(layout: Layout) -> str:
    variant = layout.extra.get("procedural")
    text = layout.category or "layout"
    if variant:
        text += " " + " ".join(f"{k}={v}" for k, v in variant.items() if k != "seed")
    return text
