"""Bird's-eye route maps over a hillshade of the DEM (matplotlib, Agg backend).

:func:`draw_routes` draws on a given :class:`matplotlib.axes.Axes`, so that the plan command
(``routes.png``) and the benchmark figures (one panel per method) share one drawing.
Coordinates are kilometres east/north of the DEM's south-west corner in its metric CRS.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .polygons import PolygonXY, ZoneShape

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .mission import Mission
    from .terrain import Terrain

__all__ = ["colours", "draw_routes", "save_routes_png", "use_file_backend"]


#: Largest number of DEM cells a map shades along its longer side (a 9-inch figure at 120 dpi
#: is about 1100 pixels wide).
_MAP_CELLS = 2000


def use_file_backend() -> None:
    """Select Agg unless a backend was chosen explicitly (no display on a GCS server)."""
    import matplotlib

    if "MPLBACKEND" not in os.environ:
        matplotlib.use("Agg")


def draw_routes(ax: Axes, terrain: Terrain, routes: Sequence[Any], mission: Mission | None = None,
                *, no_fly_xy: Sequence[tuple[str, ZoneShape]] | None = None,
                closed_mask: np.ndarray | None = None,
                label_tasks: bool = True, legend: bool = True, title: str | None = None,
                palette: Sequence[Any] | None = None) -> None:
    """Draw routes over a hillshade of ``terrain`` on ``ax``.

    Parameters
    ----------
    ax : matplotlib Axes
    terrain : Terrain
        The DEM (its metric grid sets the axes, km from the south-west corner).
    routes : sequence of route-like
        Each with ``vehicle`` (or its ``.name``) and ``waypoints`` with ``x_m``, ``y_m``,
        ``task`` (``stitch.StitchedRoute``); or an ``(name, ndarray (P, 2) of x, y)`` pair for
        a bare polyline (e.g. a baseline's grid path), whose vertices are not labelled.
    mission : Mission, optional
        Its no-fly zones are drawn (hatched red) unless ``no_fly_xy`` is given.
    no_fly_xy : sequence of (name, PolygonXY or ndarray (V, 2)), optional
        No-fly polygons in metres (holes are left clear).
    closed_mask : ndarray of bool (rows, cols), optional
        Cells closed for another reason (``ConfigSpace.above_ceiling``), outlined in black.
    label_tasks : bool
        Write each task's name beside it.
    legend, title
        Legend of the vehicles; axes title.
    palette : sequence of colours, optional
        One per route (default :func:`colours`), e.g. to keep a vehicle's colour across
        figures of different teams.
    """
    import matplotlib
    from matplotlib.colors import LightSource
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    xmin, ymin, xmax, ymax = terrain.bounds
    # A map is a few thousand pixels wide: a whole DEM tile (13 M cells) is shaded at every
    # stride-th cell, not at full size (that took 3 GB and most of a minute).
    stride = max(1, math.ceil(max(terrain.shape) / _MAP_CELLS))
    valid = terrain.valid[::stride, ::stride]
    elev = np.asarray(terrain.elevation_m[::stride, ::stride], dtype=float)
    filled = np.where(valid, elev, np.nanmin(np.where(valid, elev, np.inf)))
    # One RGB image: terrain colours shaded by the hillshade (a single opaque layer is far
    # cheaper to render than two blended ones).
    ls = LightSource(azdeg=315, altdeg=45)
    cell_m = terrain.cell_m * stride
    rgb = ls.shade(filled, cmap=matplotlib.colormaps["terrain"], blend_mode="soft",
                   vert_exag=2.0, dx=cell_m, dy=cell_m)
    rgb[~valid] = (0.15, 0.15, 0.15, 1.0)                   # DEM holes in dark grey
    extent = (0.0, (xmax - xmin) / 1e3, 0.0, (ymax - ymin) / 1e3)
    ax.imshow(rgb, extent=extent, origin="upper", interpolation="nearest")

    if closed_mask is not None and np.any(closed_mask):
        closed_mask = closed_mask[::stride, ::stride]
        rows, cols = closed_mask.shape
        gx = (np.arange(cols) + 0.5) * cell_m / 1e3
        gy = (ymax - ymin) / 1e3 - (np.arange(rows) + 0.5) * cell_m / 1e3
        ax.contourf(gx, gy, closed_mask.astype(float), levels=[0.5, 1.5], colors="none",
                    hatches=["xx"])
        ax.contour(gx, gy, closed_mask.astype(float), levels=[0.5], colors="black",
                   linewidths=0.8)

    def km(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (np.asarray(x) - xmin) / 1e3, (np.asarray(y) - ymin) / 1e3

    if no_fly_xy is None and mission is not None:
        from .mission import no_fly_xy as zones_of

        no_fly_xy = zones_of(mission, terrain)
    for name, shape in no_fly_xy or ():
        zone = PolygonXY.of(shape)
        rings = []
        for k, ring in enumerate(zone.rings):
            px, py = km(ring[:, 0], ring[:, 1])
            # Exterior counter-clockwise, holes clockwise: a hole stays clear under either
            # fill rule.
            ccw = np.dot(px, np.roll(py, -1)) - np.dot(np.roll(px, -1), py) > 0
            step = 1 if ccw == (k == 0) else -1
            ring_km = np.column_stack([px, py])[::step]
            rings.append(MplPath(np.vstack([ring_km, ring_km[:1]]), closed=True))
        outline = MplPath.make_compound_path(*rings)
        ax.add_patch(PathPatch(outline, facecolor="red", alpha=0.25, edgecolor="darkred",
                               hatch="//", lw=1.2))
        px, py = km(zone.exterior[:, 0], zone.exterior[:, 1])
        ax.annotate(name, (px.mean(), py.mean()), color="darkred", fontsize=7, ha="center",
                    va="center", weight="bold")

    for colour, route in zip(colours(len(routes)) if palette is None else palette, routes):
        if isinstance(route, tuple):
            name, xy = route
            rx, ry = km(xy[:, 0], xy[:, 1])
            ax.plot(rx, ry, "-", color=colour, lw=1.6, label=str(name))
            continue
        name = str(getattr(route.vehicle, "name", route.vehicle))
        wps = route.waypoints
        rx, ry = km(np.array([w.x_m for w in wps]), np.array([w.y_m for w in wps]))
        ax.plot(rx, ry, "-", color=colour, lw=1.6, label=f"{name} ({len(route.tasks)} tasks)")
        ax.plot(rx, ry, ".", color=colour, ms=2.5)
        ax.plot(rx[:1], ry[:1], "^", color=colour, ms=9, mec="black", mew=0.8)
        tasks = [(x, y, w.task) for x, y, w in zip(rx, ry, wps) if w.task not in (None, "home")]
        if tasks:
            tx, ty, names = zip(*tasks)
            ax.plot(tx, ty, "o", color=colour, ms=5, mec="black", mew=0.6)
            if label_tasks:
                for x, y, n in tasks:
                    ax.annotate(n, (x, y), xytext=(3, 3), textcoords="offset points",
                                fontsize=6, color="black")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    if title:
        ax.set_title(title, fontsize=10)
    if legend and len(routes):
        ax.legend(loc="upper right", fontsize=7, framealpha=0.85)


def colours(n: int) -> list[Any]:
    """``n`` well-separated colours (tab10, then tab20 for larger teams)."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def save_routes_png(path: str | os.PathLike[str], terrain: Terrain, routes: Sequence[Any],
                    mission: Mission | None = None, *, title: str | None = None,
                    closed_mask: np.ndarray | None = None, dpi: int = 120) -> Path:
    """Write a bird's-eye map of ``routes`` as a PNG (see :func:`draw_routes`).

    Returns
    -------
    Path
        The written file.
    """
    use_file_backend()
    import matplotlib.pyplot as plt

    from .atomic import write_bytes_atomic

    rows, cols = terrain.shape
    fig, ax = plt.subplots(figsize=(9.0, 9.0 * rows / cols + 0.6))
    try:
        draw_routes(ax, terrain, routes, mission, title=title, closed_mask=closed_mask)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return write_bytes_atomic(path, buf.getvalue())
