"""Figures of ``gcs-planner bench``: the objective box plot (paper Fig. 1) and the per-method
route figures (Fig. 2: a 3D terrain view beside a bird's-eye view, obstacles projected).

The bird's-eye panel is :func:`gcs_planner.plots.draw_routes` (the same map as ``plan``'s
``routes.png``); the 3D panel is drawn here.  Both use kilometres east/north of the DEM's
south-west corner.  Agg backend, nothing shown on screen.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .mission import no_fly_xy
from .plots import colours, draw_routes, use_file_backend

_MAX_SURFACE_CELLS = 90  # per axis of the 3D surface: enough relief, fast to render


def route_paths(oracle: Any, routes: Sequence[Sequence[int]], closed: bool) -> list[np.ndarray]:
    """The dense 3D polyline (P, 3) each vehicle flies: the oracle's legs, concatenated."""
    out = []
    for k, route in enumerate(routes):
        nodes = [k, *route, *([k] if closed and route else [])]
        legs = [oracle.path(a, b) for a, b in zip(nodes[:-1], nodes[1:])]
        out.append(np.vstack([legs[0], *(leg[1:] for leg in legs[1:])]) if legs else oracle.path(k, k))
    return out


def box_objective(results: Sequence[Mapping[str, Any]], methods: Sequence[str],
                  relative: Sequence[float], path: str | os.PathLike[str],
                  labels: Mapping[str, str] | None = None) -> Path:
    """Fig. 1: the distribution of J per method over all datasets and trials.

    Parameters
    ----------
    results : rows with ``method`` and ``J``
    methods : the methods, top to bottom
    relative : J / best J of the same dataset and trial, one per row of ``results``
    path : the PNG to write
    labels : display names of the methods
    """
    use_file_backend()
    import matplotlib.pyplot as plt

    labels = labels or {}
    names = [labels.get(m, m) for m in methods]
    raw = [[r["J"] / 1e3 for r in results if r["method"] == m] for m in methods]
    rel = [[q for r, q in zip(results, relative) if r["method"] == m] for m in methods]
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.45 * len(methods) + 2.2), sharey=True)
    try:
        for ax, data, xlabel in ((axes[0], raw, "objective J (km, log scale)"),
                                 (axes[1], rel, "J / best J on the same dataset and seed")):
            ax.boxplot(data, orientation="horizontal", whis=1.5, widths=0.6, showmeans=True,
                       meanprops=dict(marker="D", markerfacecolor="white", markeredgecolor="black", ms=4),
                       flierprops=dict(marker=".", ms=3, alpha=0.5))
            ax.set_xlabel(xlabel)
            ax.grid(axis="x", alpha=0.3)
        axes[0].set_xscale("log")
        axes[0].set_yticks(range(1, len(methods) + 1), names, fontsize=8)
        axes[0].invert_yaxis()
        fig.suptitle("Distribution of the objective J over the datasets and trials (lower is better)",
                     fontsize=11)
        fig.tight_layout()
        fig.savefig(path, dpi=130)
    finally:
        plt.close(fig)
    return Path(path)


def route_figure(mission: Any, oracle: Any, routes: Sequence[Sequence[int]],
                 path: str | os.PathLike[str], *, title: str, closed: bool) -> Path:
    """Fig. 2 panel pair for one plan: 3D terrain view (left) and bird's-eye view (right).

    The terrain surface is tinted red where the configuration space is blocked (no-fly zones
    and cells above the ceiling), the no-fly outlines are projected onto the ground, and each
    vehicle's route is its dense oracle path at flight altitude.
    """
    use_file_backend()
    import matplotlib.pyplot as plt
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    space = oracle.space
    terrain = space.terrain
    xmin, ymin, _, _ = terrain.bounds
    paths = route_paths(oracle, routes, closed)
    palette = colours(len(routes))
    K = len(routes)

    fig = plt.figure(figsize=(17, 7.5))
    try:
        ax3 = fig.add_subplot(1, 2, 1, projection="3d", computed_zorder=False)  # routes over the surface
        # both panels show the mission's area: the points and paths plus a margin
        every = np.vstack([oracle.points_xy, *(p[:, :2] for p in paths)])
        pad = max(0.12 * float(np.ptp(every, axis=0).max()), 5 * terrain.cell_m)
        lo_xy, hi_xy = every.min(axis=0) - pad, every.max(axis=0) + pad
        r0, c0 = terrain.rowcol(np.array([lo_xy[0]]), np.array([hi_xy[1]]))
        r1, c1 = terrain.rowcol(np.array([hi_xy[0]]), np.array([lo_xy[1]]))
        r0, c0 = max(int(r0[0]), 0), max(int(c0[0]), 0)
        r1, c1 = min(int(r1[0]), terrain.shape[0] - 1), min(int(c1[0]), terrain.shape[1] - 1)
        step = max(1, int(np.ceil(max(r1 - r0, c1 - c0) / _MAX_SURFACE_CELLS)))
        rows = np.arange(r0, r1 + 1, step)
        cols = np.arange(c0, c1 + 1, step)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        gx, gy = terrain.xy(rr, cc)
        z = np.where(terrain.valid[rr, cc], terrain.elevation_m[rr, cc], np.nan)
        finite = z[np.isfinite(z)]
        colour = colormaps["terrain"](Normalize(finite.min(), finite.max() + 1e-9)(np.nan_to_num(z, nan=finite.min())))
        colour[space.blocked[rr, cc] & terrain.valid[rr, cc]] = (0.85, 0.15, 0.15, 1.0)
        ax3.plot_surface((gx - xmin) / 1e3, (gy - ymin) / 1e3, z, facecolors=colour, rstride=1,
                         cstride=1, linewidth=0, antialiased=False, shade=False, alpha=0.75, zorder=1)
        for ring in (r for _, zone in no_fly_xy(mission, terrain) for r in zone.rings):
            ring = np.vstack([ring, ring[:1]])
            t = np.linspace(0.0, 1.0, 20)[:-1, None]
            dense = np.vstack([a + t * (b - a) for a, b in zip(ring[:-1], ring[1:])] + [ring[:1]])
            h = terrain.height(dense[:, 0], dense[:, 1])
            ax3.plot((dense[:, 0] - xmin) / 1e3, (dense[:, 1] - ymin) / 1e3, h, color="darkred", lw=1.5, zorder=3)
        for k, (p, c) in enumerate(zip(paths, palette)):
            ax3.plot((p[:, 0] - xmin) / 1e3, (p[:, 1] - ymin) / 1e3, p[:, 2], color=c, lw=2.0, zorder=4)
        pts = oracle.points_xy
        alt = space.point_altitude_m(pts[:, 0], pts[:, 1])
        owner = np.full(len(pts), -1)
        for k, r in enumerate(routes):
            owner[list(r)] = k
        for k in range(K):
            sel = np.flatnonzero(owner == k)
            ax3.scatter((pts[sel, 0] - xmin) / 1e3, (pts[sel, 1] - ymin) / 1e3, alt[sel],
                        color=palette[k], s=14, edgecolors="black", linewidths=0.4, depthshade=False, zorder=5)
        ax3.scatter((pts[:K, 0] - xmin) / 1e3, (pts[:K, 1] - ymin) / 1e3, alt[:K], marker="^",
                    color=palette, s=60, edgecolors="black", depthshade=False, zorder=6)
        ext_x, ext_y = (terrain.bounds[2] - xmin) / 1e3, (terrain.bounds[3] - ymin) / 1e3
        view_x = (max(lo_xy[0], xmin) - xmin) / 1e3, (min(hi_xy[0], terrain.bounds[2]) - xmin) / 1e3
        view_y = (max(lo_xy[1], ymin) - ymin) / 1e3, (min(hi_xy[1], terrain.bounds[3]) - ymin) / 1e3
        span_x, span_y = view_x[1] - view_x[0], view_y[1] - view_y[0]
        ax3.set_box_aspect((span_x, span_y, 0.3 * max(span_x, span_y)))
        ax3.set_xlabel("east (km)")
        ax3.set_ylabel("north (km)")
        ax3.set_zlabel("altitude AMSL (m)")
        ax3.view_init(elev=38, azim=-60)
        ax3.set_title("3D terrain view (red: blocked by no-fly zones or the ceiling)", fontsize=10)

        ax2 = fig.add_subplot(1, 2, 2)
        polylines = [(f"uav{k + 1} ({len(r)} tasks)", p[:, :2]) for k, (r, p) in enumerate(zip(routes, paths))]
        draw_routes(ax2, terrain, polylines, mission, label_tasks=False, title="bird's-eye view")
        ceiling = np.ma.masked_where(~(space.above_ceiling & terrain.valid), np.ones(terrain.shape))
        ax2.imshow(ceiling, cmap="Reds", vmin=0, vmax=1.5, alpha=0.45, origin="upper",
                   extent=(0.0, ext_x, 0.0, ext_y))
        for k in range(K):
            sel = np.flatnonzero(owner == k)
            ax2.plot((pts[sel, 0] - xmin) / 1e3, (pts[sel, 1] - ymin) / 1e3, "o", color=palette[k],
                     ms=4.5, mec="black", mew=0.5)
            ax2.plot((pts[k, 0] - xmin) / 1e3, (pts[k, 1] - ymin) / 1e3, "^", color=palette[k],
                     ms=9, mec="black", mew=0.8)
        ax2.set_xlim(*view_x)
        ax2.set_ylim(*view_y)
        fig.suptitle(title, fontsize=12)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)
    return Path(path)
