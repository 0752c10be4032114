"""A goal's search as a picture (PNG), from its search record: plain Python (matplotlib, Agg).

The table plane seen from above (x away from the robot, up in the picture; y to the left, as the
robot sees it): the box or drawer of the start state, each node as a dot at the target rod's
predicted position in it, each edge coloured by the model that predicted it, the plan's path bold,
skipped actions (no model trusted) as red crosses where they aimed, the start rods as outlines.
An edge that does not move the target rod on the plane (open_drawer, a pick) is a ring around its
node in the model's colour, with the number of such edges.
"""
from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from .markers import MODEL_COLOURS, ROD_COLOURS, SKIPPED_COLOUR, model_colour, search_picture


def picture_path(record_path: str | pathlib.Path) -> pathlib.Path:
    """Where the PNG of a record goes: beside it, same name, `.png`."""
    return pathlib.Path(record_path).with_suffix('.png')


def _outline(ax: Any, position: np.ndarray, size: np.ndarray, yaw: float, **style: Any) -> None:
    c, s = np.cos(yaw), np.sin(yaw)
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy], [hx, hy]])
    xy = corners @ np.array([[c, s], [-s, c]]) + position[:2]
    # plotted as (y, x) with y reversed: the robot's view of the table
    ax.plot(xy[:, 1], xy[:, 0], **style)


def draw_search(doc: dict[str, Any], out: str | pathlib.Path, *, title: str | None = None) -> pathlib.Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    pic = search_picture(doc)
    fig, ax = plt.subplots(figsize=(7.0, 6.0), dpi=110)
    start = pic.start
    if start is not None:
        for o in start.objects:
            if o.kind in ('box', 'drawer'):
                _outline(ax, o.position, o.size, o.yaw, color='saddlebrown', lw=1.2)
                ax.annotate(o.name, (o.position[1], o.position[0]), color='saddlebrown', fontsize=8, ha='center')
            else:
                _outline(ax, o.position, o.size, o.yaw, color=ROD_COLOURS.get(o.name, (0.4, 0.4, 0.4, 1.0)), lw=1.0, ls='--')
    # an edge that leaves the target rod where it was (open_drawer, a pick that lifts it) has no length
    # on the table plane: a ring around the node instead, one ring size per model, labelled with the count
    rings: dict[tuple[int, str], int] = {}
    for parent, child, model in pic.edges:
        a, b = pic.points[parent], pic.points[child]
        if np.linalg.norm((a - b)[:2]) < 0.004:
            rings[(parent, model)] = rings.get((parent, model), 0) + 1
            continue
        ax.annotate('', xy=(b[1], b[0]), xytext=(a[1], a[0]),
                    arrowprops=dict(arrowstyle='->', color=model_colour(model), lw=0.9, alpha=0.75, shrinkA=2, shrinkB=2))
    for (parent, model), n in sorted(rings.items()):
        a = pic.points[parent]
        size = 90 + 80 * sorted(MODEL_COLOURS).index(model) if model in MODEL_COLOURS else 60
        ax.scatter([a[1]], [a[0]], s=size, facecolors='none', edgecolors=[model_colour(model)], lw=1.2, zorder=2)
        ax.annotate(f'{n}', (a[1], a[0]), xytext=(6, 4 + 8 * sorted(MODEL_COLOURS).index(model) if model in MODEL_COLOURS else 4),
                    textcoords='offset points', fontsize=6, color=model_colour(model))
    pts = np.array([pic.points[i] for i in sorted(pic.points)])
    ax.scatter(pts[:, 1], pts[:, 0], s=9, color='black', zorder=3, label='nodes')
    if pic.plan_nodes and pic.end is not None:
        for o in pic.end.objects:
            if o.kind == 'drawer':   # where the plan leaves the drawer (opened)
                _outline(ax, o.position, o.size, o.yaw, color='saddlebrown', lw=1.0, ls=':')
    for _, aim, _ in pic.skipped:
        ax.scatter([aim[1]], [aim[0]], marker='x', s=30, color=SKIPPED_COLOUR, zorder=4)
    if len(pic.plan_nodes) >= 2:
        path = np.array([pic.points[i] for i in pic.plan_nodes])
        ax.plot(path[:, 1], path[:, 0], color='gold', lw=3.5, zorder=2, alpha=0.9)
    goal = doc.get('goal', {})
    res = doc.get('result', {})
    ax.set_title(title or f"{goal.get('task')} {goal.get('method')} seed {goal.get('seed')}: {res.get('status')}, "
                 f"{res.get('expansions')} expansions, {res.get('nodes')} nodes", fontsize=9)
    ax.set_xlabel('y (m), robot view: left is +y')
    ax.set_ylabel(f'x (m): position of {pic.target} in each node')
    ax.invert_xaxis()
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, lw=0.3)
    used = sorted({m for _, _, m in pic.edges})
    handles = [Line2D([], [], color=model_colour(m), lw=2, label=m) for m in used if m in MODEL_COLOURS or m]
    handles.append(Line2D([], [], color='gold', lw=3.5, label='plan'))
    if pic.skipped:
        handles.append(Line2D([], [], color=SKIPPED_COLOUR, marker='x', ls='', label=f'skipped ({len(pic.skipped)})'))
    ax.legend(handles=handles, fontsize=8, loc='best')
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + '.tmp.png')
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(out)
    return out
