"""Drawing the swarm with matplotlib (Agg): arena, nest, food, robots with heading and LEDs."""

from __future__ import annotations

from typing import Any

import numpy as np

from xdisc.core import RADIUS

__all__ = ["draw_frame"]

_FIGSIZE_INCHES = 5.0
_DPI = 100


def draw_frame(sim: Any, title: str | None = None) -> np.ndarray:
    """An RGB image (H, W, 3 uint8) of the current state of ``sim`` (a Simulator).

    Each robot is a disc whose front half is red when its front LED is on and whose rear
    half is blue when its rear LED is on (grey when off), with a black heading line; the
    nest is the grey circle; remaining food cells (foraging) are light green squares.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle, Wedge

    fig = Figure(figsize=(_FIGSIZE_INCHES, _FIGSIZE_INCHES), dpi=_DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.92))
    side = sim.arena
    ax.set_xlim(0, side)
    ax.set_ylim(0, side)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.add_patch(Rectangle((0, 0), side, side, fill=False, lw=2, ec="black"))
    if sim.task == "foraging":
        cell = side / sim.food.shape[0]
        for cy, cx in zip(*np.nonzero(sim.food), strict=True):
            ax.add_patch(Rectangle((cx * cell, cy * cell), cell, cell, fc="#dff0d8", ec="none"))
    nx, ny, nr = sim.nest
    ax.add_patch(Circle((nx, ny), nr, fc="#bbbbbb", ec="#888888"))
    leds = sim.leds
    for (x, y, th), (red, blue) in zip(sim.poses, leds, strict=True):
        deg = np.degrees(th)
        ax.add_patch(Wedge((x, y), RADIUS, deg - 90, deg + 90, fc="red" if red else "#999999",
                           ec="black", lw=0.5))
        ax.add_patch(Wedge((x, y), RADIUS, deg + 90, deg + 270,
                           fc="blue" if blue else "#999999", ec="black", lw=0.5))
        ax.plot([x, x + 1.6 * RADIUS * np.cos(th)], [y, y + 1.6 * RADIUS * np.sin(th)],
                color="black", lw=1)
    label = title or f"{sim.task}  step {sim.step_count}"
    if sim.task == "foraging":
        label += f"  delivered {int(sim.delivered.sum())}"
    fig.suptitle(label, fontsize=9)
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
    return image
