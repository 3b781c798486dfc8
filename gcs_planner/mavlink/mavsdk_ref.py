"""MAVSDK as a reference ground station (``mission_raw``) and vehicle (``mission_raw_server``).

MAVSDK (the native ``mavsdk`` >= 4 package, a ctypes binding of the C++ library) implements
the mission protocol independently of pymavlink; uploading with it to the fake autopilot,
reading back with it what our uploader sent, and uploading with our uploader to its
MissionRawServer (an independent vehicle) check both ends against a third party.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..errors import LinkError
from ..items import MissionItem
from .link import wire_xy, xy_from_wire

_QUIET = False  # MAVSDK's log output silenced in this process


def mavsdk_url(device: str) -> str:
    """pymavlink ``udpout:HOST:PORT`` / ``udpin:HOST:PORT`` -> MAVSDK ``udpout://HOST:PORT``."""
    scheme, _, rest = device.partition(":")
    if scheme not in ("udpin", "udpout", "tcp"):
        raise LinkError(f"{device!r}: the MAVSDK reference client takes udpin:, udpout: or tcp:")
    return f"{'tcpout' if scheme == 'tcp' else scheme}://{rest}"


class MavsdkClient:
    """A MAVSDK ground station connected to one vehicle; a context manager.

    Parameters
    ----------
    device : str
        pymavlink-style connection string of the vehicle (``udpout:127.0.0.1:14550``).
    timeout_s : float
        How long to wait for the autopilot to show up.
    quiet : bool
        Silence MAVSDK's own log lines on stdout.
    """

    def __init__(self, device: str, timeout_s: float = 5.0, quiet: bool = True) -> None:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw import MissionRaw

        _silence(quiet)
        self._mavsdk = Mavsdk(Configuration.create_with_component_type(
            ComponentType.GROUND_STATION))
        self._mavsdk.add_any_connection(mavsdk_url(device))
        system = self._mavsdk.first_autopilot(timeout_s)
        if system is None:
            self.close()
            raise LinkError(f"MAVSDK found no autopilot on {device} within {timeout_s:g} s")
        self._system = system
        self.mission_raw = MissionRaw(system)

    def upload(self, items: Sequence[MissionItem]) -> None:
        """``mission_raw.upload_mission`` (raises ``MissionRawError`` on failure)."""
        self.mission_raw.upload_mission([to_mavsdk(it) for it in items])

    def download(self) -> list[MissionItem]:
        """``mission_raw.download_mission``."""
        return [from_mavsdk(m) for m in self.mission_raw.download_mission()]

    def close(self) -> None:
        self._mavsdk.destroy()

    def __enter__(self) -> MavsdkClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class MavsdkVehicle:
    """A MAVSDK autopilot with a MissionRawServer listening on ``udpin://127.0.0.1:port``.

    Its HEARTBEAT names MAV_AUTOPILOT_GENERIC, so our uploader sends it the items without the
    home item, as to any autopilot but ArduPilot.  :attr:`missions` collects every mission it
    received (MAVSDK's own ``MissionItem`` converted back to ours).
    """

    def __init__(self, quiet: bool = True) -> None:
        import socket

        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw_server import MissionRawServer

        _silence(quiet)
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        self.port: int = probe.getsockname()[1]
        probe.close()
        self._mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        self._mavsdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        self._server = MissionRawServer(self._mavsdk.server_component())
        self.missions: list[list[MissionItem]] = []
        self._server.subscribe_incoming_mission(
            lambda _result, plan, _ud: self.missions.append(
                [from_mavsdk(m) for m in plan.mission_items]))

    @property
    def gcs_url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def close(self) -> None:
        self._mavsdk.destroy()

    def __enter__(self) -> MavsdkVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _silence(quiet: bool) -> None:
    """Once per process: MAVSDK keeps one log callback, and replacing it while another
    instance logs from its thread frees a callback still in use."""
    from mavsdk import log_subscribe

    global _QUIET
    if quiet and not _QUIET:
        log_subscribe(lambda *_: True)
        _QUIET = True


def to_mavsdk(it: MissionItem) -> Any:
    """A MAVSDK ``mission_raw.MissionItem`` (MISSION_ITEM_INT fields)."""
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    x, y = wire_xy(it)
    return RawItem(seq=it.seq, frame=it.frame, command=it.command, current=it.current,
                   autocontinue=it.autocontinue, param1=it.param1, param2=it.param2,
                   param3=it.param3, param4=it.param4, x=x, y=y, z=it.alt_m, mission_type=0)


def from_mavsdk(m: Any) -> MissionItem:
    """Our :class:`MissionItem` from a MAVSDK ``mission_raw.MissionItem``."""
    lat, lon = xy_from_wire(m.command, m.x, m.y)
    return MissionItem(seq=m.seq, frame=m.frame, command=m.command, lat_deg=lat,
                       lon_deg=lon, alt_m=float(m.z), param1=float(m.param1),
                       param2=float(m.param2), param3=float(m.param3),
                       param4=float(m.param4), current=m.current, autocontinue=m.autocontinue)
