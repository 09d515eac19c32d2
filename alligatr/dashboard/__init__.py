"""The dashboard: a flight on a map in the browser, live with the operator's controls, or recorded.

:func:`live` serves a running mission (``alligatr-fsm run ... --dashboard PORT``);
:func:`recorded` serves a flight file with a time slider (``alligatr-fsm dashboard FLIGHT``).
Both draw the same :class:`~alligatr.dashboard.board.Board` frames: the field, the drone and
its cameras' footprints, the estimates with their error ellipses, the current phase's guards
with their values, the data gathered, the vehicle and the event log.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from alligatr.dashboard.feed import LiveFeed
    from alligatr.dashboard.server import DashboardServer
    from alligatr.mission.model import Mission

__all__ = ["diagram_svg", "live", "recorded"]


def diagram_svg(mission: Mission) -> str | None:
    """The mission's state diagram as SVG text (``alligatr-fsm graph``'s), or None without dot."""
    from alligatr.errors import GraphvizMissing
    from alligatr.graph.dot import render, to_dot
    from alligatr.graph.model import mission_diagram

    try:
        svg = render(to_dot(mission_diagram(mission)), "svg").decode("utf-8")
    except (GraphvizMissing, RuntimeError):
        return None
    start = svg.find("<svg")  # the page takes the element, not the XML prologue
    return svg[start:] if start >= 0 else svg


def live(mission: Mission, host: str, port: int) -> tuple[LiveFeed, DashboardServer]:
    """A live dashboard's feed (give it to the run as an observer) and its server, listening.

    Raises:
        DashboardError: The address cannot be bound.
    """
    from alligatr.dashboard.board import Board, layout
    from alligatr.dashboard.feed import LiveFeed
    from alligatr.dashboard.server import DashboardServer

    feed = LiveFeed()
    server = DashboardServer(layout(mission, diagram_svg=diagram_svg(mission)),
                             board=Board(mission), feed=feed, host=host, port=port)
    server.start()
    return feed, server


def recorded_frames(path: str) -> tuple[Mission, list[dict[str, Any]], list[str]]:
    """A flight file's mission, its frames (one per tick, and the end), and the reader's warnings.

    Raises:
        FlightFileError: The file cannot be read as a flight.
    """
    from alligatr.dashboard.board import Board
    from alligatr.flightdata.reader import read_flight
    from alligatr.flightdata.replay import Recording, flight_mission

    flight = read_flight(path)
    mission = flight_mission(Recording.of(flight))
    board = Board(mission)
    frames = []
    for record in flight.records:
        board.apply(record.topic, record.data)
        if record.topic in ("/tick", "/flight/end"):
            frames.append(board.frame())
    return mission, frames, list(flight.warnings)


def recorded(path: str, host: str, port: int) -> tuple[DashboardServer, list[str]]:
    """A recorded flight's dashboard, listening; and the reader's warnings.

    Raises:
        FlightFileError: The file cannot be read as a flight.
        DashboardError: The address cannot be bound.
    """
    from alligatr.dashboard.board import layout
    from alligatr.dashboard.server import DashboardServer

    mission, frames, warnings = recorded_frames(path)
    server = DashboardServer(layout(mission, diagram_svg=diagram_svg(mission)), frames=frames,
                             host=host, port=port)
    server.start()
    return server, warnings
