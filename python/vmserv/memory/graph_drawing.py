"""The picture of a memory's graph, with an image path highlighted."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import numpy as np

from vmserv.memory.visual_memory import VisualMemory

__all__ = ["draw_graph"]


def draw_graph(
    memory: VisualMemory,
    out: str | Path,
    path_names: list[str] | None = None,
    poses: dict | None = None,
) -> Path:
    """Draw the base graph to an image file; the image path, when given, highlighted.

    Nodes are placed at the ground-truth camera positions (x, y) when ``poses`` (as in
    ``poses.json``: name -> [tx, ty, tz, tux, tuy, tuz]) is given, used for the drawing only;
    else by a spring layout (seeded).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = memory.graph.copy()
    path_names = list(path_names or [])
    for n in path_names:
        if n not in g:
            g.add_node(n)
    if poses and all(n in poses for n in memory.names):
        pos = {n: (poses[n][0], poses[n][1]) for n in memory.names}
        extra = [n for n in g if n not in pos]
        if extra:  # query images: beside their path neighbour
            for n in extra:
                i = path_names.index(n) if n in path_names else -1
                nb = path_names[1] if i == 0 else path_names[-2] if i > 0 else None
                bx, by = pos.get(nb, (0.0, 0.0))
                pos[n] = (bx + 0.05, by + 0.05)
        layout = "ground-truth camera positions (drawing only)"
    else:
        pos = nx.spring_layout(g, seed=0, weight="matches")
        layout = "spring layout"
    fig, ax = plt.subplots(figsize=(8, 7))
    w = np.array([g.edges[e].get("matches", 1) for e in g.edges]) if g.edges else np.array([])
    widths = 0.3 + 2.5 * (w / w.max()) if len(w) else []
    nx.draw_networkx_edges(g, pos, ax=ax, width=widths, edge_color="0.7")
    nx.draw_networkx_nodes(g, pos, ax=ax, node_size=30, node_color="tab:blue")
    if len(path_names) >= 2:
        pe = list(zip(path_names[:-1], path_names[1:]))
        for a, b in pe:
            if not g.has_edge(a, b):
                g.add_edge(a, b)
        nx.draw_networkx_edges(g, pos, edgelist=pe, ax=ax, width=3.0, edge_color="tab:red")
        nx.draw_networkx_nodes(
            g, pos, nodelist=path_names, ax=ax, node_size=60, node_color="tab:red"
        )
        nx.draw_networkx_labels(
            g, pos, labels={path_names[0]: "initial", path_names[-1]: "desired"}, ax=ax,
            font_size=9,
        )  # fmt: skip
    ax.set_title(
        f"{memory.folder.name}: {g.number_of_nodes()} images, "
        f"{memory.graph.number_of_edges()} edges ({layout})"
    )
    if poses:
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
