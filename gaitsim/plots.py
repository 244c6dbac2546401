"""Figures shared by the jobs: stick figures and time series."""
from __future__ import annotations

import numpy as np

# Segments of the stick figure as pairs of point names (see Model.point_names).
STICK = [("hip", "shoulder")] + [
    pair for side in "rl" for pair in (
        ("hip", f"knee_{side}"), (f"knee_{side}", f"ankle_{side}"), (f"ankle_{side}", f"heel_{side}"),
        (f"heel_{side}", f"metatarsal_{side}"), (f"metatarsal_{side}", f"ankle_{side}"))
]
SIDE_COLOURS = {"r": "tab:red", "l": "tab:blue"}


def draw_stick_figure(ax, model, x, params, alpha=1.0, com=True):
    """Draw the model at state x on a matplotlib axis (right side red, left blue)."""
    pts = dict(zip(model.point_names, model.points(x, params)))
    for a, b in STICK:
        side = b[-1] if b[-2] == "_" else None
        colour = SIDE_COLOURS.get(side, "k")
        ax.plot([pts[a][0], pts[b][0]], [pts[a][1], pts[b][1]], "-", color=colour, lw=2, alpha=alpha,
                solid_capstyle="round")
    if com:
        ax.plot(*pts["com"], "o", color="k", ms=4, alpha=alpha)
    return pts


def use_agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_angles(ax, model, t, states, names, title):
    """Coordinates `names` of the model states (n, >= nx) against time, in degrees."""
    for name in names:
        ax.plot(t, np.degrees(states[:, model.index("state", name)]), label=name)
    ax.set(xlabel="time (s)", ylabel="angle (deg)", title=title)
    ax.legend(fontsize=7, ncol=2)


def save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
