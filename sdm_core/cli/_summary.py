"""Readable text summaries of layouts for the CLI."""

from __future__ import annotations

from ..structures import GROUND, Layout


def summarize_layout(layout: Layout) -> str:
    """Several lines: counts, the support tree from the ground, symmetry pairs, equal-length groups."""
    groups = layout.equal_length_groups()
    lines = [f"category: {layout.category or '-'}; {layout.n_parts} parts, {len(layout.support)} support edges, "
             f"{len(layout.symmetry)} symmetry pairs, {len(groups)} equal-length groups "
             f"({'derived' if layout.equal_length is None else 'explicit'})"]
    children: dict[str, list] = {}
    for edge in layout.support:
        children.setdefault(edge.supporter, []).append(edge)
    supported = {e.supported for e in layout.support}
    roots = [GROUND] + [p.name for p in layout.parts if p.name not in supported and p.name in children]
    seen: set[str] = set()

    def walk(name: str, depth: int) -> None:
        for edge in children.get(name, ()):
            how = edge.kind.value + (f" {edge.axis}" if edge.axis and edge.kind.value == "side" else "")
            again = " (see above)" if edge.supported in seen else ""
            lines.append(f"{'  ' * (depth + 1)}-> {edge.supported} [{how}]{again}")
            if not again:
                seen.add(edge.supported)
                walk(edge.supported, depth + 1)

    lines.append("support:")
    for root in roots:
        lines.append(f"  {root}")
        walk(root, 1)
    loose = [p.name for p in layout.parts if p.name not in supported and p.name not in children]
    if loose:
        lines.append(f"  unsupported and supporting nothing: {', '.join(loose)}")
    for sym in layout.symmetry:
        lines.append(f"symmetry: {sym.parts[0]} <-> {sym.parts[1]} plane {[round(v, 4) for v in sym.plane.tolist()]}")
    for group in groups:
        lines.append(f"equal length along {group.axis}: {', '.join(group.parts)}")
    for name, attrs in layout.fixed.items():
        lines.append(f"fixed: {name} {', '.join(attrs)}")
    return "\n".join(lines)
