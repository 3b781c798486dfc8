"""The flying half of the fake autopilot: arming, flight modes, AUTO, battery and flight faults.

:class:`FakeFlight` is what a :class:`~gcs_planner.mavlink.fake_autopilot.FakeAutopilot` does
between mission transfers.  It follows ArduPilot Copter (PX4 where the fake runs as PX4):

* **Arming** (MAV_CMD_COMPONENT_ARM_DISARM): only on the ground and in an armable mode
  (:mod:`~gcs_planner.mavlink.modes`; not AUTO unless ``AUTO_OPTIONS`` bit 0 allows it);
  home is reset to where the vehicle arms, as ArduPilot does.  Disarming in the air needs
  the force code 21196 and drops the vehicle.
* **Modes** (SET_MODE, MAV_CMD_DO_SET_MODE): AUTO is refused without a mission, and on the
  ground armed when item 1 is not a NAV_TAKEOFF ("Auto: Missing Takeoff Cmd").  Armed on the
  ground in AUTO the mission waits for the pilot's throttle -- here for
  MAV_CMD_MISSION_START (which also switches to AUTO), or starts at once with
  ``AUTO_OPTIONS`` bit 1 ("allow takeoff without raising throttle").  PX4 takes off when
  armed in MISSION.  In the air: AUTO flies the mission on from the current item, RTL flies
  home and lands, LAND descends where it is, every other mode holds position.
* **Flying**: every path is the checker's flight model,
  :func:`gcs_planner.flight.fly_mission` (take-off climb, straight legs at the cruise
  speed with DO_CHANGE_SPEED applied, holds, RTL/LAND), resumed mid-air
  (:class:`~gcs_planner.flight.Resume`) after a set-current, a mode change or an upload.
  MISSION_ITEM_REACHED is sent when an item completes (after its hold; DO_ items as the
  vehicle passes them), MISSION_CURRENT when the current item changes.
* **A mission uploaded while flying** replaces the stored items but not the navigation
  command in progress: the vehicle finishes its current item as it was, then carries on
  with the new items after it; a set-current switches to the new item at once (the MAVLink
  mission service's note on ArduPilot; ``AP_Mission::replace_cmd``).
* **Battery**: drains with flight time (``endurance_s`` from full to empty in the air, a
  tenth of that armed on the ground), reported in SYS_STATUS (voltage of a LiPo pack,
  current, remaining %); the low-battery failsafe (BATT_FS_LOW_ACT) switches to RTL or LAND.
* **Clock**: flight and battery run ``speedup`` times faster than the wall clock
  (``time_boot_ms`` in the telemetry is that clock, as SITL's); the link and the mission
  protocol keep real time, so ground stations behave as with a real vehicle.
* **Faults** (:class:`FlightFaults`, seconds of flight after take-off on the vehicle's
  clock): the radio goes silent both ways (the vehicle flies on, as ArduPilot does with
  its GCS failsafe off, the default); the battery fails (loses half its charge and drains
  three times faster); the reported GPS position drifts away from the true one.

Not modelled: pre-arm checks beyond mode and battery, the auto-disarm 10 s after arming on
the ground, wind, RC input.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import items as mi
from ..errors import GcsPlannerError
from ..mission import Vehicle  # imported up front: the first take-off must not wait for it
from ..flight import FlownPath, Resume, VehicleMission, fly_mission
from .link import mavlink
from .modes import FlightMode, mode_named, mode_of

if TYPE_CHECKING:
    from ..terrain import Terrain

__all__ = ["AUTO_ALLOW_ARMING", "AUTO_ALLOW_TAKEOFF", "Battery", "FakeFlight", "FlightFaults",
           "FlightOptions", "flat_terrain"]

#: AUTO_OPTIONS bits of ArduCopter.
AUTO_ALLOW_ARMING = 1
AUTO_ALLOW_TAKEOFF = 2
#: COMPONENT_ARM_DISARM param2 that forces arming/disarming (ArduPilot, PX4).
FORCE_MAGIC = 21196
#: A failed battery keeps this share of its charge and drains this many times faster.
BATTERY_FAIL_KEEP = 0.5
BATTERY_FAIL_DRAIN = 3.0
#: LiPo cell voltage full and empty (linear in between: enough for a ground station).
CELL_FULL_V, CELL_EMPTY_V = 4.2, 3.5
#: GLOBAL_POSITION_INT: one per second of vehicle time, between these wall-clock rates.
POSITION_MIN_HZ, POSITION_MAX_HZ = 4.0, 100.0
_ON_GROUND, _IN_AIR = mavlink.MAV_LANDED_STATE_ON_GROUND, mavlink.MAV_LANDED_STATE_IN_AIR


@dataclass(frozen=True)
class Battery:
    """The fake vehicle's battery.

    Attributes
    ----------
    endurance_s : float
        Flight time from full to empty (vehicle clock).
    capacity_mah : float
        Reported consumption scales with it (SYS_STATUS current, STATUSTEXT).
    cells : int
        LiPo cells in series (voltage).
    low_pct : float
        Remaining charge at which the low-battery failsafe acts.
    failsafe : {"rtl", "land", "none"}
        What it does then (ArduPilot BATT_FS_LOW_ACT; operators set RTL).
    """

    endurance_s: float = 3600.0
    capacity_mah: float = 5200.0
    cells: int = 4
    low_pct: float = 15.0
    failsafe: str = "rtl"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.endurance_s) and self.endurance_s > 0):
            raise GcsPlannerError(f"battery endurance {self.endurance_s} s: give seconds > 0")
        if not 0 <= self.low_pct < 100:
            raise GcsPlannerError(f"battery low level {self.low_pct} %: give 0..100")
        if self.failsafe not in mi.FAILSAFE_ACTIONS:
            raise GcsPlannerError(f"battery failsafe {self.failsafe!r}: use one of "
                                  f"{', '.join(mi.FAILSAFE_ACTIONS)}")


@dataclass(frozen=True)
class FlightFaults:
    """Faults of a flight, at seconds of flight after take-off on the vehicle's clock.

    Attributes
    ----------
    lost_at_s : float, optional
        The radio goes silent both ways (nothing sent, nothing heard); the vehicle flies on.
    battery_fail_at_s : float, optional
        The battery loses half its charge and drains three times faster from then on.
    gps_drift_mps : float
        Speed at which the reported position drifts away from the true one.
    gps_drift_at_s : float
        When the drift starts.
    seed : int
        Seeds the drift's direction.
    """

    lost_at_s: float | None = None
    battery_fail_at_s: float | None = None
    gps_drift_mps: float = 0.0
    gps_drift_at_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("lost_at_s", "battery_fail_at_s", "gps_drift_mps", "gps_drift_at_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise GcsPlannerError(f"fault {name} = {v}: give a number >= 0")


def flat_terrain(lat_deg: float, lon_deg: float, ground_amsl_m: float) -> Terrain:
    """Level ground at ``ground_amsl_m`` for 100 km around a point (a fake without a DEM)."""
    from ..terrain import Terrain, utm_crs

    crs = utm_crs(lat_deg, lon_deg)
    x, y = Terrain.from_array(np.zeros((1, 1)), x0_m=0.0, y0_m=0.0, cell_m=1.0,
                              crs=crs).to_xy(np.array([lat_deg]), np.array([lon_deg]))
    cell = 100_000.0
    return Terrain.from_array(np.full((3, 3), float(ground_amsl_m)), x0_m=float(x[0]) - 1.5 * cell,
                              y0_m=float(y[0]) + 1.5 * cell, cell_m=cell, crs=crs)


@dataclass(frozen=True)
class FlightOptions:
    """How a fake vehicle flies.

    Attributes
    ----------
    speedup : float
        Vehicle seconds per wall-clock second.
    terrain : Terrain, optional
        Ground heights (terrain-frame items fly over it); default level ground at home.
    speed_mps, climb_rate_mps : float
        Cruise speed (until a DO_CHANGE_SPEED) and climb/descent rate.
    battery : Battery
    faults : FlightFaults
    auto_options : int
        ArduCopter AUTO_OPTIONS (bit 0 allow arming in AUTO, bit 1 take off without throttle).
    """

    speedup: float = 1.0
    terrain: Terrain | None = None
    speed_mps: float = 12.0
    climb_rate_mps: float = 3.0
    battery: Battery = Battery()
    faults: FlightFaults = FlightFaults()
    auto_options: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speedup) and self.speedup > 0):
            raise GcsPlannerError(f"speedup {self.speedup}: give a factor > 0")
        if not (self.speed_mps > 0 and self.climb_rate_mps > 0):
            raise GcsPlannerError("speed and climb rate must be positive")


class FakeFlight:
    """One simulated vehicle in flight (module notes).  Not thread-safe: the fake autopilot
    calls it under its own lock.

    Parameters
    ----------
    firmware : {"ardupilot", "px4"}
    home : (lat_deg, lon_deg, alt_amsl_m)
        Where it stands; its ground altitude is home's altitude.
    options : FlightOptions
    now : float
        The wall clock at start (``time.monotonic()``).
    """

    def __init__(self, *, firmware: str = "ardupilot",
                 home: tuple[float, float, float] = (33.2185, -98.1580, 320.0),
                 options: FlightOptions = FlightOptions(), now: float = 0.0) -> None:
        faults = options.faults
        self.firmware, self.options = firmware, options
        self.speedup, self.battery, self.faults = options.speedup, options.battery, faults
        self.auto_options = int(options.auto_options)
        self.base_speed_mps, self.climb_rate_mps = options.speed_mps, options.climb_rate_mps
        self.terrain = options.terrain if options.terrain is not None else flat_terrain(*home)
        # ArduPilot numbers items with home at 0; PX4 reports seq - 1 (no home item).
        self.seq_offset = 0 if firmware == mi.Firmware.ARDUPILOT else 1
        self.mode: FlightMode = mode_named(
            firmware, "STABILIZE" if firmware == mi.Firmware.ARDUPILOT else "LOITER")
        self.items: list[mi.MissionItem] = []
        self.current = 0
        self.armed = self.airborne = self.crashed = self.lost = False
        self.mission_running = self.mission_complete = False
        self.speed_mps = self.base_speed_mps
        self.battery_pct = 100.0
        self.flight_s = 0.0
        self.sim_s = 0.0
        self._wall = now
        self._drain = 1.0
        self._battery_failed = False
        self._failsafe = False
        (x,), (y,) = self.terrain.to_xy(np.array([home[0]]), np.array([home[1]]))
        self.x, self.y, self.z = float(x), float(y), float(home[2])
        self.home = (float(home[0]), float(home[1]), float(home[2]))
        self.ground_m  # loads the compiled height kernel now, not at the first arming
        self.velocity = (0.0, 0.0, 0.0)        # east, north, up m/s
        self._path: FlownPath | None = None
        self._path_t0 = 0.0
        self._path_is_mission = False
        self._path_items: list[mi.MissionItem] = []
        self._seg_end_s = np.empty(0)
        self._next_seg = 0
        angle = random.Random(faults.seed).uniform(0.0, 2 * math.pi)
        self._drift_dir = (math.cos(angle), math.sin(angle))
        self._outbox: list[Any] = []

    # -- what the autopilot reports --------------------------------------------------------

    @property
    def ground_m(self) -> float:
        h = float(self.terrain.height(np.array([self.x]), np.array([self.y]))[0])
        return h if math.isfinite(h) else self.home[2]

    def reported_latlon(self) -> tuple[float, float]:
        """Latitude and longitude the GPS reports (the true position plus any drift)."""
        drift = self.faults.gps_drift_mps * max(self.flight_s - self.faults.gps_drift_at_s, 0.0)
        lat, lon = self.terrain.to_latlon(np.array([self.x + drift * self._drift_dir[0]]),
                                          np.array([self.y + drift * self._drift_dir[1]]))
        return float(lat[0]), float(lon[0])

    def position_period_s(self) -> float:
        """Wall seconds between GLOBAL_POSITION_INT: one per vehicle second, 4..100 Hz."""
        return 1.0 / min(max(self.speedup, POSITION_MIN_HZ), POSITION_MAX_HZ)

    def heartbeat(self, mav_type: int, autopilot: int) -> Any:
        base = self.mode.base_mode | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        if self.crashed:
            status = mavlink.MAV_STATE_EMERGENCY
        elif self._failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        elif self.airborne:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(mav_type, autopilot, base, self.mode.custom_mode,
                                                 status, 3)

    def sys_status(self) -> Any:
        pct = self.battery_pct / 100.0
        volts = self.battery.cells * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * pct)
        amps = 0.0
        if self.armed:
            amps = self.battery.capacity_mah / 1000.0 * 3600.0 / self.battery.endurance_s
            amps *= self._drain * (1.0 if self.airborne else 0.1)
        return mavlink.MAVLink_sys_status_message(
            0, 0, 0, 0, round(volts * 1000), round(amps * 100), int(round(self.battery_pct)),
            0, 0, 0, 0, 0, 0)

    def global_position(self) -> Any:
        lat, lon = self.reported_latlon()
        ve, vn, vu = self.velocity
        heading = (math.degrees(math.atan2(ve, vn)) % 360.0) if (ve or vn) else 0.0
        return mavlink.MAVLink_global_position_int_message(
            int(self.sim_s * 1000) & 0xFFFFFFFF, round(lat * 1e7), round(lon * 1e7),
            round(self.z * 1000), round((self.z - self.home[2]) * 1000),
            round(vn * 100), round(ve * 100), round(-vu * 100), round(heading * 100) % 36000)

    def mission_current(self) -> Any:
        """MISSION_CURRENT as ArduPilot sends it: ``total`` excludes home (PX4 has none)."""
        total = max(len(self.items) - 1, 0)
        if total == 0:
            state = mavlink.MISSION_STATE_NO_MISSION
        elif self.mission_complete:
            state = mavlink.MISSION_STATE_COMPLETE
        elif self.mission_running:
            state = mavlink.MISSION_STATE_ACTIVE
        else:
            state = mavlink.MISSION_STATE_NOT_STARTED
        return mavlink.MAVLink_mission_current_message(
            max(self.current - self.seq_offset, 0), total, state,
            int(self.mode.behaviour == "mission"))

    def extended_sys_state(self) -> Any:
        return mavlink.MAVLink_extended_sys_state_message(
            mavlink.MAV_VTOL_STATE_UNDEFINED, _IN_AIR if self.airborne else _ON_GROUND)

    def take_messages(self) -> list[Any]:
        """Event messages (MISSION_ITEM_REACHED, MISSION_CURRENT, STATUSTEXT) to send now."""
        out, self._outbox = self._outbox, []
        return out

    # -- commands ---------------------------------------------------------------------------

    def command(self, cmd: int, params: Sequence[float]) -> int | None:
        """MAV_RESULT of a command the flight handles, None for one it does not."""
        p1, p2 = params[0], params[1]
        ok, failed = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return ok if self.arm(p1 == 1.0, force=int(p2) == FORCE_MAGIC) else failed
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(p1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink.MAV_RESULT_UNSUPPORTED
            # ArduPilot: param2 is the mode number; PX4: param2 main mode, param3 sub mode.
            custom = int(p2) if self.firmware == mi.Firmware.ARDUPILOT else (
                (int(p2) << 16) | (int(params[2]) << 24))
            return ok if self.set_mode(custom) else failed
        if cmd == mavlink.MAV_CMD_MISSION_START:
            if p1 or p2:  # first/last item: ArduPilot does not support a range
                return mavlink.MAV_RESULT_DENIED
            return ok if self.mission_start() else failed
        named = {mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: "RTL", mavlink.MAV_CMD_NAV_LAND: "LAND",
                 mavlink.MAV_CMD_NAV_LOITER_UNLIM: "LOITER"}
        if cmd in named:
            return ok if self.set_mode(mode_named(self.firmware, named[cmd]).custom_mode) \
                else failed
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return ok  # streams run at their fixed rates (module notes)
        return None

    def arm(self, arm: bool, *, force: bool = False) -> bool:
        """Arm or disarm; False (with a STATUSTEXT saying why) when refused."""
        if not arm:
            if not self.armed:
                return True
            if self.airborne and not force:
                self._text(mavlink.MAV_SEVERITY_WARNING, "Disarm: vehicle is flying")
                return False
            self.armed = False
            if self.airborne:  # forced: the motors stop and it falls where it is
                self._crash("forced disarm in the air")
            return True
        if self.armed:
            return True
        if self.crashed:
            self._text(mavlink.MAV_SEVERITY_CRITICAL, "PreArm: vehicle crashed")
            return False
        allowed = self.mode.armable or (self.mode.behaviour == "mission" and (
            self.firmware == mi.Firmware.PX4 or self.auto_options & AUTO_ALLOW_ARMING))
        if not allowed and not force:
            self._text(mavlink.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
            return False
        if self.battery_pct <= self.battery.low_pct and not force:
            self._text(mavlink.MAV_SEVERITY_CRITICAL, "PreArm: Battery below minimum arming level")
            return False
        self.armed = True
        lat, lon = self.reported_latlon()
        self.home = (lat, lon, self.ground_m)  # ArduPilot resets home where it arms
        if self.mode.behaviour == "mission" and (self.firmware == mi.Firmware.PX4
                                                 or self.auto_options & AUTO_ALLOW_TAKEOFF):
            self._start_mission()
        return True

    def set_mode(self, custom_mode: int) -> bool:
        """Change the flight mode; False when the firmware would refuse it."""
        mode = mode_of(self.firmware, custom_mode)
        if mode is None:
            return False
        if mode.behaviour == "mission":
            if len(self.items) < 2:
                self._text(mavlink.MAV_SEVERITY_CRITICAL, "Mode change to AUTO failed: no mission")
                return False
            if (self.firmware == mi.Firmware.ARDUPILOT and self.armed and not self.airborne
                    and self.items[1].command != mi.Command.NAV_TAKEOFF):
                self._text(mavlink.MAV_SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd")
                return False
        changed = mode != self.mode
        self.mode = mode
        if not changed:
            return True
        if mode.behaviour == "mission":
            if self.airborne:
                self._resume_mission(1 if self.mission_complete else self.current)
            elif self.armed and (self.firmware == mi.Firmware.PX4
                                 or self.auto_options & AUTO_ALLOW_TAKEOFF):
                self._start_mission()
        elif self.airborne:
            self._leave_mission()
        return True

    def mission_start(self) -> bool:
        """MAV_CMD_MISSION_START: AUTO, and start (or resume) the mission."""
        auto = mode_named(self.firmware,
                          "AUTO" if self.firmware == mi.Firmware.ARDUPILOT else "MISSION")
        if not self.set_mode(auto.custom_mode):
            return False
        if not self.mission_running and self.armed:
            if self.airborne:
                self._resume_mission(1 if self.mission_complete else self.current)
            else:
                self._start_mission()
        return True

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT (``seq`` as the firmware numbers it)."""
        seq += self.seq_offset
        if not 0 <= seq < len(self.items) or len(self.items) < 2:
            return False
        seq = max(seq, 1)
        if self.airborne and self.mode.behaviour == "mission":
            self._resume_mission(seq)
        else:
            self.current = seq
            self.mission_complete = False
        self._outbox.append(self.mission_current())
        return True

    def set_mission(self, items: Sequence[mi.MissionItem]) -> None:
        """A mission was stored (home at 0, ArduPilot numbering)."""
        old, new = self.items, list(items)
        self.items = new
        flying = self.airborne and self.mode.behaviour == "mission" and self.mission_running
        if flying and self._path is not None and self._path_is_mission and self.current < len(old):
            # The navigation command in progress stays as it was loaded; the new items
            # take over after it.
            cur = self.current
            merged = new[:cur] + old[len(new):cur] + [old[cur].with_seq(cur)] + new[cur + 1:]
            self._fly(merged, self._resume_at(cur), mission=True)
        elif self.current >= len(new):
            self.current = 0

    # -- the clock ------------------------------------------------------------------------

    def update(self, now: float) -> None:
        """Advance the vehicle to wall time ``now``: position, battery, faults, events."""
        dt = max(now - self._wall, 0.0) * self.speedup
        self._wall = now
        if dt <= 0:
            return
        before = (self.x, self.y, self.z)
        self.sim_s += dt
        if self._path is not None:
            self._follow_path()
        if self.airborne:
            self.flight_s += dt
        self.velocity = tuple((b - a) / dt for a, b in zip(before, (self.x, self.y, self.z)))
        self._battery_and_faults(dt)

    def _battery_and_faults(self, dt: float) -> None:
        f, b = self.faults, self.battery
        if not self.armed:
            return
        if (f.battery_fail_at_s is not None and not self._battery_failed
                and self.flight_s >= f.battery_fail_at_s):
            self._battery_failed = True
            self.battery_pct *= BATTERY_FAIL_KEEP
            self._drain *= BATTERY_FAIL_DRAIN
        rate = 100.0 / b.endurance_s * self._drain * (1.0 if self.airborne else 0.1)
        self.battery_pct = max(self.battery_pct - rate * dt, 0.0)
        if f.lost_at_s is not None and self.flight_s >= f.lost_at_s and self.flight_s > 0:
            self.lost = True
        if not self.airborne:
            return
        if self.battery_pct <= 0.0:
            self._crash("battery empty")
        elif self.battery_pct <= b.low_pct and not self._failsafe:
            self._failsafe = True
            used = (100.0 - self.battery_pct) / 100.0 * b.capacity_mah
            volts = b.cells * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.battery_pct / 100)
            self._text(mavlink.MAV_SEVERITY_CRITICAL,
                       f"Battery 1 is low {volts:.2f}V used {used:.0f} mAh")
            if b.failsafe != "none":
                name = {"rtl": "RTL", "land": "LAND"}[b.failsafe]
                self.set_mode(mode_named(self.firmware, name).custom_mode)

    # -- paths ------------------------------------------------------------------------------

    def home_item(self) -> mi.MissionItem:
        """Item 0 as ArduPilot reports it: its own home (set where it last armed)."""
        lat, lon, alt = self.home
        return mi.MissionItem(0, mi.Frame.GLOBAL, mi.Command.NAV_WAYPOINT, lat, lon, alt)

    def _resume_at(self, seq: int) -> Resume:
        lat, lon = self.terrain.to_latlon(np.array([self.x]), np.array([self.y]))
        return Resume(seq, float(lat[0]), float(lon[0]), self.z, self.speed_mps)

    def _fly(self, items: Sequence[mi.MissionItem], resume: Resume | None, *,
             mission: bool) -> None:
        lat, lon, _ = self.home
        vehicle = Vehicle("fake", lat, lon, speed_mps=self.base_speed_mps,
                          climb_rate_mps=self.climb_rate_mps)
        items = [self.home_item(), *items[1:]]
        path = fly_mission(VehicleMission("fake", items, resume=resume), self.terrain, vehicle)
        self._path, self._path_t0, self._path_is_mission = path, self.sim_s, mission
        self._path_items = items
        self._seg_end_s = path.t_s[path.seg_ends()]
        self._next_seg = 0
        if mission:
            self.mission_running, self.mission_complete = True, False
            self._set_current(int(path.seg_item[0]))

    def _start_mission(self) -> None:
        """Take off into the mission: from item 1 (a new or completed mission), else
        climbing straight towards the current item, as ArduPilot resumes on the ground."""
        self.airborne = True
        self.speed_mps = self.base_speed_mps
        if self.current <= 1 or self.mission_complete:
            self._fly(self.items, None, mission=True)
        else:
            self._fly(self.items, self._resume_at(self.current), mission=True)

    def _resume_mission(self, seq: int) -> None:
        self._fly(self.items, self._resume_at(max(seq, 1)), mission=True)

    def _leave_mission(self) -> None:
        """In the air in a non-mission mode: RTL / LAND paths, or hold where it is."""
        self.mission_running = False
        lat, lon = self.terrain.to_latlon(np.array([self.x]), np.array([self.y]))
        here = Resume(1, float(lat[0]), float(lon[0]), self.z, self.speed_mps)
        if self.mode.behaviour == "return":
            end = mi.MissionItem(1, mi.Frame.MISSION, mi.Command.NAV_RETURN_TO_LAUNCH)
        elif self.mode.behaviour == "land":
            end = mi.MissionItem(1, mi.Frame.GLOBAL_RELATIVE_ALT, mi.Command.NAV_LAND,
                                 here.lat_deg, here.lon_deg, 0.0)
        else:
            self._path = None
            return
        self._fly([self.home_item(), end], here, mission=False)

    def _follow_path(self) -> None:
        path = self._path
        assert path is not None
        t = self.sim_s - self._path_t0
        while self._next_seg < self._seg_end_s.size and self._seg_end_s[self._next_seg] <= t:
            g = self._next_seg
            self._next_seg += 1
            item = int(path.seg_item[g])
            following = int(path.seg_item[g + 1]) if g + 1 < path.seg_item.size else None
            if self._path_is_mission and item != following:
                self._completed(item, following)
        t = min(t, path.duration_s)
        self.x = float(np.interp(t, path.t_s, path.x_m))
        self.y = float(np.interp(t, path.t_s, path.y_m))
        self.z = float(np.interp(t, path.t_s, path.z_m))
        if self.sim_s - self._path_t0 < path.duration_s:
            return
        self._path = None
        if self._path_is_mission:
            self.mission_running, self.mission_complete = False, True
            self._text(mavlink.MAV_SEVERITY_INFO, "Mission complete")
            self._outbox.append(self.mission_current())
        if not path.airborne[-1]:  # landed: ArduPilot disarms
            self.airborne = self.armed = False
            self.z = self.ground_m
            self._text(mavlink.MAV_SEVERITY_INFO, "Disarming motors")

    def _completed(self, seq: int, following: int | None) -> None:
        """Item ``seq`` is done: MISSION_ITEM_REACHED, then the DO_ items up to the next."""
        self._reached(seq)
        if following is not None and following > seq:
            for it in self._path_items[seq + 1:following]:
                if it.command == mi.Command.DO_CHANGE_SPEED and it.param2 > 0:
                    self.speed_mps = float(it.param2)
                self._reached(it.seq)
        if following is not None:
            self._set_current(following)

    def _reached(self, seq: int) -> None:
        if seq >= self.seq_offset:
            self._outbox.append(mavlink.MAVLink_mission_item_reached_message(
                seq - self.seq_offset))

    def _set_current(self, seq: int) -> None:
        if seq != self.current:
            self.current = seq
            self._outbox.append(self.mission_current())

    def _crash(self, why: str) -> None:
        self.crashed, self.airborne, self.armed = True, False, False
        self._path, self.mission_running = None, False
        self.z = self.ground_m
        self._text(mavlink.MAV_SEVERITY_EMERGENCY, f"Crash: {why}")

    def _text(self, severity: int, text: str) -> None:
        self._outbox.append(mavlink.MAVLink_statustext_message(severity, text.encode()[:50]))

