"""A lossy UDP hop between a ground station and any vehicle (tests and benchmarks).

:class:`FaultyProxy` listens on 127.0.0.1 for a ground station and relays every datagram to
a vehicle's UDP port and back, each way through :class:`~gcs_planner.mavlink.fake_autopilot.Faults`
(loss, duplication, reordering, delay): the same faults the fake autopilot injects on its own
link, in front of a vehicle that has none of its own, such as MAVSDK's MissionRawServer.
Loopback only; one thread; a context manager.
"""

from __future__ import annotations

import select
import socket
import threading

from .fake_autopilot import DatagramScheduler, Faults

_MAX_DATAGRAM = 65535


class FaultyProxy:
    """Relay ``127.0.0.1:port`` <-> ``127.0.0.1:vehicle_port`` through ``faults``.

    Parameters
    ----------
    vehicle_port : int
        The vehicle's UDP port on 127.0.0.1 (it listens there, ``udpin``).
    faults : Faults
        Applied to every datagram in each direction independently.

    Attributes
    ----------
    port : int
        Where the ground station sends (``udpout:127.0.0.1:{port}``).
    """

    def __init__(self, vehicle_port: int, faults: Faults) -> None:
        self._sched = DatagramScheduler(faults)
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(("127.0.0.1", 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind(("127.0.0.1", 0))
        self._vehicle = ("127.0.0.1", int(vehicle_port))
        self._gcs: tuple[str, int] | None = None
        self.port: int = self._front.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="faulty-proxy", daemon=True)

    @property
    def gcs_url(self) -> str:
        """The connection string a ground station uses to reach the vehicle through here."""
        return f"udpout:127.0.0.1:{self.port}"

    def _send(self, outbound: bool, data: bytes) -> None:
        if outbound:
            self._back.sendto(data, self._vehicle)
        elif self._gcs is not None:
            self._front.sendto(data, self._gcs)

    def _run(self) -> None:
        while not self._stop.is_set():
            wait = min(0.05, max(self._sched.next_due_s(), 0.0))
            ready, _, _ = select.select([self._front, self._back], [], [], wait)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(_MAX_DATAGRAM)
                except OSError:
                    continue
                outbound = sock is self._front
                if outbound:
                    self._gcs = addr
                for copy in self._sched.schedule(data, outbound):
                    self._send(outbound, copy)
            for outbound, data in self._sched.due():
                self._send(outbound, data)

    def start(self) -> FaultyProxy:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._front.close()
        self._back.close()

    def __enter__(self) -> FaultyProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
