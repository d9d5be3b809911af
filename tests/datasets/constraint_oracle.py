"""A direct, loop-by-loop reading of docs/refinement.md's constraint families, used as a test oracle.

Deliberately naive and independent of any formulation code: it looks at the boxes only.
"""

from __future__ import annotations

import numpy as np

AX = {"x": 0, "y": 1, "z": 2}


def direction(layout, edge):
    if edge.kind.value == "below":
        return 1, 1
    if edge.kind.value == "above":
        return 1, -1
    t = AX[edge.axis]
    return t, (1 if layout.part(edge.supporter).center[t] < layout.part(edge.supported).center[t] else -1)


def violations(layout, *, eps=0.1, ground_y=None, formulation="paper"):
    """Largest violation per family (0.0 for an empty family) of `layout` against itself as the input."""
    out = dict.fromkeys(("symmetry", "equal_length", "support", "ground", "containment", "stable"), 0.0)
    if ground_y is None:
        ground_y = min(p.center[1] - p.half_size[1] for p in layout.parts)
    lows = np.array([p.center - p.half_size for p in layout.parts])
    highs = np.array([p.center + p.half_size for p in layout.parts])
    nest_tol = 0.005 * float(np.max(highs.max(axis=0) - lows.min(axis=0)))  # docs/refinement.md
    held_otherwise = {e.supported for e in layout.support if e.supporter == "ground" or e.kind.value != "below"}
    for sym in layout.symmetry:
        a, b = layout.part(sym.parts[0]), layout.part(sym.parts[1])
        n, d = sym.normal, sym.offset
        diff = a.center - b.center
        out["symmetry"] = max(out["symmetry"], abs(((a.center + b.center) / 2) @ n + d),
                              float(np.linalg.norm(diff - (diff @ n) * n)),
                              float(np.abs(a.half_size - b.half_size).max()))
    for group in layout.equal_length_groups():
        t = AX[group.axis]
        first = layout.part(group.parts[0]).half_size[t]
        for name in group.parts:
            out["equal_length"] = max(out["equal_length"], abs(layout.part(name).half_size[t] - first))
    below: dict[str, list] = {}
    for edge in layout.support:
        j = layout.part(edge.supported)
        if edge.supporter == "ground":
            out["ground"] = max(out["ground"], abs(j.center[1] - j.half_size[1] - ground_y))
            continue
        i = layout.part(edge.supporter)
        t, s = direction(layout, edge)
        if edge.kind.value == "below":
            below.setdefault(edge.supported, []).append(i)
        if formulation == "contact":
            # along s x[t]: they meet and the supported part ends beyond the supporter
            lo_i, hi_i = sorted((s * (i.center[t] - i.half_size[t]), s * (i.center[t] + i.half_size[t])))
            lo_j, hi_j = sorted((s * (j.center[t] - j.half_size[t]), s * (j.center[t] + j.half_size[t])))
            if edge.depth is None:
                out["support"] = max(out["support"], lo_j - hi_i, hi_i - hi_j)
            else:  # the overlap hi_i - lo_j within depth x the supported part's half size
                low, high = edge.depth
                out["support"] = max(out["support"], low * j.half_size[t] - (hi_i - lo_j),
                                     (hi_i - lo_j) - high * j.half_size[t])
            for a in range(3):
                if a == t:
                    continue
                li, hi, lj, hj = (i.center[a] - i.half_size[a], i.center[a] + i.half_size[a],
                                  j.center[a] - j.half_size[a], j.center[a] + j.half_size[a])
                nested = min(max(li - lj, hj - hi), max(lj - li, hi - hj))
                v = nested if nested <= nest_tol else max(li - hj, lj - hi)
                out["containment"] = max(out["containment"], v)
            continue
        f = i.center[t] + s * i.half_size[t]
        g = j.center[t] - s * j.half_size[t]
        pen = s * (f - g)
        low, high = edge.depth if edge.depth is not None else (eps, 2 * eps)
        out["support"] = max(out["support"], low * j.half_size[t] - pen, pen - high * j.half_size[t])
        worst = []
        for inner, outer in ((i, j), (j, i)):
            v = 0.0
            for a in range(3):
                if a != t:
                    v = max(v, (outer.center[a] - outer.half_size[a]) - (inner.center[a] - inner.half_size[a]),
                            (inner.center[a] + inner.half_size[a]) - (outer.center[a] + outer.half_size[a]))
            worst.append(v)
        out["containment"] = max(out["containment"], min(worst))
    for name, supporters in below.items():
        if formulation == "contact" and name in held_otherwise:
            continue  # contact: stable is for parts held from below only
        j = layout.part(name)
        for a in (0, 2):
            low = min(supporters, key=lambda p: p.center[a] - p.half_size[a])
            high = max(supporters, key=lambda p: p.center[a] + p.half_size[a])
            v = max((low.center[a] - low.half_size[a]) - j.center[a], j.center[a] - (high.center[a] + high.half_size[a]))
            if formulation == "contact" and v > nest_tol:
                continue  # contact: kept only along the axes where the input holds it
            out["stable"] = max(out["stable"], v)
    return {k: max(0.0, float(v)) for k, v in out.items()}
