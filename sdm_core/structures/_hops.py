"""Contact-graph distance from anchor parts (shared by the StructureNet import and mesh analysis)."""

from __future__ import annotations

import numpy as np


def hops_from(anchored, pairs, n: int) -> np.ndarray:
    """(n,) float: contacts between each part and the nearest anchored part (inf when unreachable).

    `anchored` is an (n,) bool mask, `pairs` an iterable of undirected (a, b) index pairs. O(n + E).
    """
    neighbours = [[] for _ in range(n)]
    for a, b in pairs:
        neighbours[a].append(b)
        neighbours[b].append(a)
    hops = np.full(n, np.inf)
    frontier = [int(k) for k in np.flatnonzero(anchored)]
    hops[frontier] = 0
    while frontier:
        nxt = []
        for k in frontier:
            for m in neighbours[k]:
                if hops[m] == np.inf:
                    hops[m] = hops[k] + 1
                    nxt.append(m)
        frontier = nxt
    return hops
