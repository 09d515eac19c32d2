"""The simulated autopilot's links: the companion's socket, the ground station's, and routing.

Replies go to the peer heard from (pymavlink's ``tcpin`` and ``udpin`` do that); a second link
(``gcs``) is routed as ArduPilot routes: what the companion sends without a target or to
another system reaches the ground station, what the ground station sends to another component
reaches the companion, and the ground station's commands to the autopilot are answered on its
own link. A dead ground-station link never stops the autopilot.
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, Any

# The simulator is, with alligatr.vehicles.mavlink, a pymavlink importer (STYLE.md's layout). Its
# MAVLink 2 dialect module is used directly rather than through mavutil's process-wide dialect
# selection, so the autopilot always speaks MAVLink 2 whatever MAVLINK20 says.
from pymavlink import mavutil
from pymavlink.dialects.v20 import (
    ardupilotmega as mavlink2,
)

_TCP_READ_BYTES = 4096
_MAX_READS_PER_STEP = 256  # a flood of input cannot stall a step forever


class Routing:
    """The links: opened, read every step, and routed between."""

    system_id: int
    component_id: int
    _banner: bytes | None  # written once, before the first MAVLink byte, when a peer is there

    def _open_links(self, url: str, gcs: str | None) -> None:
        """Open the companion's link (``url``) and the ground station's (``gcs``, if any).

        Raises:
            ValueError: For a ground-station URL whose port is not a port.
            OSError: When a socket cannot be opened.
        """
        self._conn: Any = mavutil.mavlink_connection(
            url, source_system=self.system_id, source_component=self.component_id)
        self._mav: Any = mavlink2.MAVLink(self._conn, srcSystem=self.system_id,
                                          srcComponent=self.component_id)
        self._mav.robust_parsing = True  # a console's bytes become BAD_DATA, not exceptions
        self._gcs_conn: Any = None
        self._gcs_mav: Any = None
        if gcs is not None:
            port = gcs.rsplit(":", 1)[-1]
            if gcs.startswith(("udp", "tcp")) and port.isdigit() and not 0 <= int(port) <= 65535:
                raise ValueError(f"port {port} is not a port (0 to 65535)")
            self._gcs_conn = mavutil.mavlink_connection(
                gcs, source_system=self.system_id, source_component=self.component_id)
            self._gcs_mav = mavlink2.MAVLink(self._gcs_conn, srcSystem=self.system_id,
                                             srcComponent=self.component_id)
            self._gcs_mav.robust_parsing = True
        self._companion_mav = self._mav

    def _receive(self) -> None:
        conn = self._conn
        for _ in range(_MAX_READS_PER_STEP):
            data = conn.recv(_TCP_READ_BYTES)  # a tcpin connection accepts its peer here
            self._write_banner()
            if not data:
                if isinstance(data, bytes) and getattr(conn, "listen", None) is not None:
                    self._drop_tcp_peer()
                break
            for msg in self._mav.parse_buffer(bytes(data)) or ():
                self._handle(msg)
                if self._gcs_conn is not None and not self._only_for_me(msg):
                    self._to_gcs(self._gcs_conn.write, msg.get_msgbuf())  # routed on
        if self._gcs_conn is not None:
            self._receive_gcs()

    @staticmethod
    def _to_gcs(send: Any, *args: Any) -> None:
        """Send on the ground station's link: a dead one never stops the autopilot."""
        with contextlib.suppress(OSError, OverflowError):
            send(*args)

    def _receive_gcs(self) -> None:
        """The ground station's messages: ours answered on its link, the rest routed on."""
        for _ in range(_MAX_READS_PER_STEP):
            try:
                data = self._gcs_conn.recv(_TCP_READ_BYTES)
            except OSError:
                break
            if not data:
                break
            for msg in self._gcs_mav.parse_buffer(bytes(data)) or ():
                if msg.get_type() == "BAD_DATA":
                    continue
                if not self._only_for_me(msg):
                    with contextlib.suppress(OSError):
                        self._conn.write(msg.get_msgbuf())  # routed on to the companion
                target = getattr(msg, "target_system", None)
                if target is None or target in (0, self.system_id):
                    self._mav = self._gcs_mav  # replies go back where it came from
                    try:
                        self._handle(msg)
                    finally:
                        self._mav = self._companion_mav

    def _only_for_me(self, msg: Any) -> bool:
        """A message addressed to this autopilot alone (not broadcast, not another's)."""
        target = getattr(msg, "target_system", None)
        if target is None or target != self.system_id:
            return False
        component = getattr(msg, "target_component", None)
        return component is None or component == self.component_id

    def _drop_tcp_peer(self) -> None:
        # pymavlink's tcpin returns b"" at the peer's orderly shutdown (and "" when there is
        # simply nothing to read) but keeps the dead socket; close it, as pymavlink does on a
        # socket error, so that the next peer is accepted.
        conn = self._conn
        if conn.port is not None:
            conn.port.close()
            conn.port = None
            conn.fd = conn.listen.fileno()

    def _write_banner(self) -> None:
        if self._banner is None or not self._has_peer():
            return
        banner, self._banner = self._banner, None
        self._conn.write(banner)

    def _has_peer(self) -> bool:
        conn = self._conn
        if getattr(conn, "listen", None) is not None:  # tcpin: once a peer is accepted
            return conn.port is not None
        if getattr(conn, "udp_server", False):  # udpin: once someone has sent
            return bool(conn.clients)
        return True  # it connected out

    def _is_for_me(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.system_id):
            return False
        return target_component is None or target_component in (0, self.component_id)

    if TYPE_CHECKING:  # the commands' part handles what is read

        def _handle(self, msg: Any) -> None: ...
