"""How far vehicles flying their missions stay apart, and deconfliction.

Each vehicle is flown by the flight model of :mod:`gcs_planner.flight`.  Separation flies
every vehicle on a common clock (each takes off at its start delay) and finds every pair
closer than ``min_separation_m`` horizontally while closer than ``min_vertical_m``
vertically while both are airborne (a vehicle parked on its pad, before its start delay or
after landing, is no traffic: pad spacing is the launch crew's).  Positions are sampled on a
time grid (0.5 s by default) and, between two grid times, both vehicles move linearly, so the
closest horizontal approach within each step is solved exactly rather than sampled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from . import items as mi
from .errors import PlanningError
from .flight import GOTO_COMMANDS, FlownPath, VehicleMission, fly_mission, resolve_vehicle

if TYPE_CHECKING:
    from .mission import Mission
    from .terrain import Terrain

__all__ = ["Conflict", "Deconfliction", "deconflict", "find_conflicts"]


# -- separation on a common clock -------------------------------------------------------------

LAYER_MARGIN_M = 5.0   # default layer spacing = min_vertical_m + this


@dataclass(frozen=True)
class Conflict:
    """A loss of separation between two vehicles.

    Attributes
    ----------
    a, b : str
        The two vehicles.
    t_start_s, t_end_s : float
        The time interval (mission clock, takeoff of the earliest vehicle at 0) during which
        they are closer than both minima, to the time step.
    t_closest_s : float
        Time of the closest horizontal approach within the interval.
    x_m, y_m : float
        Midpoint between the two vehicles at that time (terrain CRS).
    horizontal_m, vertical_m : float
        Their horizontal and vertical distances at that time.
    seq_a, seq_b : int
        The items each vehicle is flying to at that time.
    """

    a: str
    b: str
    t_start_s: float
    t_end_s: float
    t_closest_s: float
    x_m: float
    y_m: float
    horizontal_m: float
    vertical_m: float
    seq_a: int
    seq_b: int


@dataclass(frozen=True)
class _State:
    """One vehicle's position on the common time grid."""

    name: str
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    airborne: np.ndarray
    seq: np.ndarray


def _state(path: FlownPath, delay_s: float, grid: np.ndarray) -> _State:
    """Where ``path`` is at each grid time when its takeoff starts at ``delay_s``.

    Before the takeoff the vehicle stands at home; after its last item it stays at the final
    point (on the ground after a landing, hovering otherwise).
    """
    tt = grid - delay_s
    x = np.interp(tt, path.t_s, path.x_m)
    y = np.interp(tt, path.t_s, path.y_m)
    z = np.interp(tt, path.t_s, path.z_m)
    idx = np.clip(np.searchsorted(path.t_s, tt, side="right") - 1, 0, path.t_s.size - 1)
    flying = path.airborne.any()
    started = (tt > 0) | (bool(path.airborne[0]) & (tt >= 0))  # a resumed flight is up at 0
    airborne = flying & started & ((tt < path.duration_s) | path.ends_airborne)
    return _State(path.name, x, y, z, airborne, path.seg_item[path.seg[idx]])


def _grid(paths: Sequence[FlownPath], delays_s: Sequence[float], step_s: float) -> np.ndarray:
    end = max((d + p.duration_s for p, d in zip(paths, delays_s)), default=0.0)
    return np.arange(0.0, end + 2 * step_s, step_s)


def _pair_conflicts(a: _State, b: _State, grid: np.ndarray, min_separation_m: float,
                    min_vertical_m: float) -> list[Conflict]:
    """Every loss of separation between two vehicles, solved exactly within each time step."""
    if grid.size < 2:
        return []
    rx, ry, rz = a.x - b.x, a.y - b.y, a.z - b.z
    dx, dy = np.diff(rx), np.diff(ry)
    dd = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dd > 0, -(rx[:-1] * dx + ry[:-1] * dy) / dd, 0.0)
    s = np.clip(s, 0.0, 1.0)
    hmin = np.hypot(rx[:-1] + s * dx, ry[:-1] + s * dy)
    vmin = np.where(rz[:-1] * rz[1:] <= 0, 0.0, np.minimum(np.abs(rz[:-1]), np.abs(rz[1:])))
    air = (a.airborne[:-1] | a.airborne[1:]) & (b.airborne[:-1] | b.airborne[1:])
    bad = (hmin < min_separation_m) & (vmin < min_vertical_m) & air
    if not bad.any():
        return []
    edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out = []
    for k0, k1 in zip(starts, stops):
        k = k0 + int(np.argmin(hmin[k0:k1]))
        f = s[k]
        mid = lambda u, v: 0.5 * ((u[k] + f * (u[k + 1] - u[k])) + (v[k] + f * (v[k + 1] - v[k])))  # noqa: E731
        out.append(Conflict(
            a=a.name, b=b.name, t_start_s=float(grid[k0]), t_end_s=float(grid[k1]),
            t_closest_s=float(grid[k] + f * (grid[k + 1] - grid[k])),
            x_m=float(mid(a.x, b.x)), y_m=float(mid(a.y, b.y)),
            horizontal_m=float(hmin[k]), vertical_m=float(abs(rz[k] + f * (rz[k + 1] - rz[k]))),
            seq_a=int(a.seq[k + (f > 0.5)]), seq_b=int(b.seq[k + (f > 0.5)]),
        ))
    return out


def find_conflicts(paths: Sequence[FlownPath], delays_s: Sequence[float], *,
                   min_separation_m: float, min_vertical_m: float,
                   time_step_s: float = 0.5) -> list[Conflict]:
    """Every pair of vehicles closer than both minima at the same time.

    Parameters
    ----------
    paths : sequence of FlownPath
        One per vehicle (from :func:`fly_mission`).
    delays_s : sequence of float
        Start delay of each vehicle (its takeoff begins at this time).
    min_separation_m, min_vertical_m : float
        A conflict is a horizontal distance below ``min_separation_m`` *and* a vertical one
        below ``min_vertical_m``, with both airborne.
    time_step_s : float
        Grid step of the common clock.  Within a step both vehicles move linearly and the
        closest horizontal approach is solved in closed form, so fast crossings are not
        stepped over; a turn inside a step is cut by at most ``speed * step / 2``.

    Returns
    -------
    list of Conflict
        One per vehicle pair and contiguous interval, in pair order.
    """
    grid = _grid(paths, delays_s, time_step_s)
    states = [_state(p, d, grid) for p, d in zip(paths, delays_s)]
    out: list[Conflict] = []
    for i in range(len(states)):
        for j in range(i + 1, len(states)):
            out += _pair_conflicts(states[i], states[j], grid, min_separation_m, min_vertical_m)
    return out


# -- deconfliction ------------------------------------------------------------------------------

def _raised(vm: VehicleMission, offset_m: float) -> VehicleMission:
    """The mission with every flown altitude (takeoff and go-to items) raised by ``offset_m``."""
    if offset_m == 0:
        return vm
    moved = GOTO_COMMANDS | {mi.Command.NAV_TAKEOFF}
    items = [replace(it, alt_m=it.alt_m + offset_m)
             if i > 0 and it.command in moved and it.frame in mi.ALTITUDE_FRAMES else it
             for i, it in enumerate(vm.items)]
    return replace(vm, items=items)


def _colour(n: int, edges: set[tuple[int, int]]) -> list[int]:
    """Greedy graph colouring in index order: the smallest layer no neighbour has."""
    colours = [0] * n
    for i in range(n):
        taken = {colours[j] for a, b in edges for j in (a, b) if i in (a, b) and j < i}
        colours[i] = next(c for c in range(n) if c not in taken)
    return colours


@dataclass(frozen=True)
class Deconfliction:
    """What :func:`deconflict` decided, as the missions to fly and the reasons for them.

    Attributes
    ----------
    missions : list of VehicleMission
        The missions, with their vehicles resolved: for ``layers`` every flown altitude of a
        raised vehicle raised by its layer, for ``delay`` ``vehicle.start_delay_s`` set.
    delays_s : dict of str to float
        The start delay of every vehicle by name (its own, or the one ``delay`` gave it).
    layers_m : dict of str to float
        The altitude layer of each vehicle ``layers`` raised (metres above its planned
        altitudes); empty for ``delay``, or when nothing conflicted.
    """

    missions: list[VehicleMission]
    delays_s: dict[str, float]
    layers_m: dict[str, float]


def deconflict(missions: Sequence[VehicleMission], terrain: Terrain, mission: Mission,
               mode: str = "layers", spacing_m: float | None = None, *,
               delay_step_s: float = 10.0, time_step_s: float = 0.5) -> Deconfliction:
    """Remove separation conflicts by altitude layers or staggered start times, and re-check.

    ``layers`` gives vehicles that meet distinct altitude layers, every flown altitude raised
    by ``layer * spacing_m`` (issue 7: H_safety + i * spacing); layers come from a greedy
    colouring of the conflict graph, so vehicles that never meet share layer 0 and the
    fewest vehicles are raised.  ``delay`` keeps the altitudes and delays vehicles, in
    mission order, by the smallest multiple of ``delay_step_s`` that leaves them clear of
    every vehicle already scheduled.  The result is re-flown and checked for separation;
    the caller re-runs :func:`gcs_planner.checks.run_checks` for everything else (a raised
    layer may break ``max_agl_m`` or the ceiling).

    Parameters
    ----------
    missions : sequence of VehicleMission
    terrain : Terrain
    mission : Mission
        ``min_separation_m``, ``min_vertical_m`` and the vehicles (speeds, start delays).
    mode : {"layers", "delay"}
    spacing_m : float, optional
        Layer spacing; default ``mission.min_vertical_m + 5``.
    delay_step_s : float
        Granularity of the start delays.
    time_step_s : float
        Clock step of the separation check.

    Returns
    -------
    Deconfliction
        The missions to fly, every vehicle's start delay and the layers given.

    Raises
    ------
    PlanningError
        The conflicts cannot be removed (name the pair and what to try).
    """
    if mode not in ("layers", "delay"):
        raise ValueError(f"mode must be 'layers' or 'delay', got {mode!r}")
    sep, vert = float(mission.min_separation_m), float(mission.min_vertical_m)
    vms = [replace(vm, vehicle=resolve_vehicle(vm, mission)) for vm in missions]
    delays = [float(vm.vehicle.start_delay_s) for vm in vms]
    paths = [fly_mission(vm, terrain, vm.vehicle, model=vm.model or "copter") for vm in vms]
    conflicts = find_conflicts(paths, delays, min_separation_m=sep, min_vertical_m=vert,
                               time_step_s=time_step_s)
    layers: dict[str, float] = {}
    if conflicts and mode == "layers":
        vms, layers = _layers(vms, paths, delays, conflicts, terrain, sep, vert, time_step_s,
                              spacing_m if spacing_m is not None else vert + LAYER_MARGIN_M)
    elif conflicts:
        delays = _delays(vms, paths, delays, sep, vert, time_step_s, delay_step_s)
        vms = [replace(vm, vehicle=replace(vm.vehicle, start_delay_s=d))
               for vm, d in zip(vms, delays)]
    return Deconfliction(missions=vms, delays_s={vm.name: d for vm, d in zip(vms, delays)},
                         layers_m=layers)


def _layers(vms: list[VehicleMission], paths: list[FlownPath], delays: list[float],
            conflicts: list[Conflict], terrain: Terrain, sep: float, vert: float,
            step_s: float, spacing_m: float
            ) -> tuple[list[VehicleMission], dict[str, float]]:
    """The missions on their layers and the layer (m) of each raised vehicle."""
    index = {vm.name: i for i, vm in enumerate(vms)}
    edges: set[tuple[int, int]] = set()
    for _ in range(len(vms)):
        new = {(index[c.a], index[c.b]) for c in conflicts}
        if new <= edges:
            break  # every meeting pair already has distinct layers: the spacing is too small
        edges |= new
        colours = _colour(len(vms), edges)
        layered = [_raised(vm, c * spacing_m) for vm, c in zip(vms, colours)]
        paths = [fly_mission(vm, terrain, vm.vehicle, model=vm.model or "copter")
                 for vm in layered]
        conflicts = find_conflicts(paths, delays, min_separation_m=sep, min_vertical_m=vert,
                                   time_step_s=step_s)
        if not conflicts:
            return layered, {vm.name: c * spacing_m for vm, c in zip(vms, colours) if c > 0}
    c = conflicts[0]
    raise PlanningError(
        f"vehicles {c.a} and {c.b} still come within {c.horizontal_m:.0f} m horizontally and "
        f"{c.vertical_m:.0f} m vertically at t = {c.t_closest_s:.0f} s after altitude layers "
        f"{spacing_m:.0f} m apart; try a larger layer spacing or --deconflict delay")


def _delays(vms: list[VehicleMission], paths: list[FlownPath], base: list[float], sep: float,
            vert: float, step_s: float, delay_step_s: float) -> list[float]:
    delays = list(base)
    for i in range(1, len(vms)):
        others = list(zip(paths[:i], delays[:i]))
        horizon = max(d + p.duration_s for p, d in others) + delay_step_s
        d = base[i]
        while True:
            grid = _grid([p for p, _ in others] + [paths[i]], [dj for _, dj in others] + [d],
                         step_s)
            me = _state(paths[i], d, grid)
            found = [c for p, dj in others
                     for c in _pair_conflicts(_state(p, dj, grid), me, grid, sep, vert)]
            if not found:
                break
            d += delay_step_s
            if d > horizon + base[i]:
                c = found[0]
                raise PlanningError(
                    f"vehicle {vms[i].name}: no start delay up to {horizon:.0f} s keeps it "
                    f"clear of {c.a}: they still meet {c.horizontal_m:.0f} m apart at "
                    f"t = {c.t_closest_s:.0f} s ({c.a} flying to item {c.seq_a}, "
                    f"{c.b} to item {c.seq_b}); move a start or try --deconflict layers")
        delays[i] = d
    return delays
