"""A whole run: the mission flown on the mock vehicle in a simulated world.

:class:`SimulatedRun` ties the parts together on one simulated clock (integer microseconds,
so frame and tick times never drift):

- every camera frame (at each sensor's rate): the physics and the world advance to the
  frame's time; the camera sees the ground vehicles from the drone's TRUE pose, and the frame
  is stored with the pose the autopilot REPORTS (its altimeter bias and attitude noise
  included), which is all the localizer will know;
- every planner tick (at the mission's rate): the frames since the last tick are localized
  (through each sensor's :class:`~alligatr.sensing.SensorPipeline`) and fed to the tracker in
  time order, the engine ticks, and its setpoint goes to the vehicle.

Two camera modes: ``detections`` projects the vehicles into pixels with noise, detection
failures and false positives (:class:`~alligatr.sim.detections.DetectionsCamera`), so the real
localizers, tracker and engine run at thousands of times real time; ``render`` draws each
frame (:mod:`alligatr.sim.render`, at 1280 x 720) and runs the mission's real detectors.

On a live vehicle (``mavlink``: an autopilot, real or simulated) the run follows the
autopilot's clock instead of stepping physics, and a third camera mode, ``capture``, reads
real cameras (:mod:`alligatr.capture`). Operator commands (:mod:`alligatr.operator`: start,
hover, resume, abort, manual) come through :attr:`SimulatedRun.inbox` from the terminal and
from the vehicle from ground stations; each is carried out on the next tick and recorded. A
vehicle that can talk to ground stations gets a STATUSTEXT for every phase change, fault and
operator command, and the mission's state as named values once a second.

Every call into a plugin (detectors, localizers, motion primitives) is timed against its
budget, one planner tick (:mod:`alligatr.budgets`): a call that returns but overran it is a
fault of the plugin, counted with its other faults, told once and then as a count at most
every :data:`FAULT_TEXT_PERIOD_S`, and in the summary with the longest. A live vehicle that
left GUIDED while the planner waited for such a call (the MAVLink vehicle's watchdog hands
the copter to ``operator.on_crash`` when setpoints stop) is told so, and the summary of a run
that ended without the copter names that overrun as the cause.

Randomness comes from the run's seed only: the world, each camera and the vehicle draw from
their own generators seeded from it, so a run is reproducible bit for bit, and changing the
camera's error rates does not change how the vehicles drive. Nothing here reads the wall
clock except the pacing of ``speed`` (real time or a multiple of it) and the timing of plugin
calls, neither of which affects what happens: an overrun is told and counted, and what the
call returned is used as if it had been quick.
"""

from __future__ import annotations

import bisect
import math
import random
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from alligatr.api import Detection, Frame, MotionContext, Observation, VehicleAttitude
from alligatr.budgets import Budgets, Fault, call_timed, format_s, overruns_cut_short
from alligatr.engine.core import Change, Decision, Engine, suspension
from alligatr.errors import PluginError, VehicleError, describe_exception, plugins_fault
from alligatr.mission.model import Mission, PluginRef
from alligatr.operator import Inbox, Record, Request
from alligatr.perception.pipeline import SensorPipeline
from alligatr.registry import Registry
from alligatr.tracking import KINDS, Tracker

__all__ = ["Overruns", "RunOptions", "RunResult", "SimulatedRun", "TargetReport"]

CameraMode = Literal["detections", "render", "capture"]
_US = 1_000_000
_POLL_S = 0.0005  # how often a run on a live vehicle looks at the autopilot's clock
_POSE_HISTORY = 120  # poses kept for real frames: 4 s at 30 Hz, far more than a detector lags
#: A real frame takes the reported pose nearest its capture if one is this close in time
#: (poses come at the autopilot's telemetry rate, 10 Hz by default, 4 Hz on a slow radio).
_POSE_GAP_S = 0.3
#: How long a run may go on after the time limit, to fly home: then it stops whatever happens.
HOME_GRACE_S = 90.0
#: The drone is home when it is this close to the pad, horizontally.
HOME_RADIUS_M = 1.0
RENDER_SIZE = (1280, 720)
#: A vehicle that had armed has landed once it reports itself disarmed for this long (a
#: disarmed copter is on the ground: autopilots disarm only there; the reported height is
#: not asked, since a barometer drifts by metres over a flight).
LANDED_FOR_S = 1.0
#: How often the mission's state goes to the ground stations (NAMED_VALUE_FLOAT), seconds.
TELEMETRY_PERIOD_S = 1.0
#: A plugin's repeated faults reach the ground stations at most this often, seconds.
FAULT_TEXT_PERIOD_S = 10.0


@dataclass(frozen=True)
class RunOptions:
    """How to run.

    Attributes:
        seed: The run's seed: the world, the cameras and the vehicle derive theirs from it.
        camera: ``detections``, ``render``, or ``capture``: real cameras (``sources``) on a
            live vehicle, their frames stamped with the autopilot's clock at capture.
        speed: Simulated seconds per wall second; None as fast as possible.
        detection_failure: The probability a camera misses a vehicle in view, per frame.
        false_positive: The probability of a false detection, per frame.
        vehicle: The vehicle plugin: ``mock`` (simulated, stepped by the run) or a live one
            such as ``mavlink``, whose autopilot keeps its own clock: the run follows it, and
            the simulated cameras see the world from the pose the vehicle reports.
        vehicle_params: The vehicle's parameters (the mock's get the run's seed too).
        world: Options of the ground vehicles' model (``max_speed_mps``, ...), or a callable
            that builds the world (scenario tests script the vehicles).
        wait_start: Connect and check the vehicle, then wait for the operator's ``start``
            (terminal or ground station) before launching.
        sources: With ``camera="capture"``: each sensor's OpenCV source (a device index, a
            ``/dev/videoN``, a video file or a GStreamer pipeline, :mod:`alligatr.capture`).
        budgets: How long each plugin call may take, wall seconds; None: one tick of the
            mission's planner (:meth:`alligatr.budgets.Budgets.per_tick`).
    """

    seed: int = 0
    camera: CameraMode = "detections"
    speed: float | None = None
    detection_failure: float = 0.0
    false_positive: float = 0.0
    vehicle: str = "mock"
    vehicle_params: Mapping[str, Any] = field(default_factory=dict)
    world: Mapping[str, Any] | Callable[[Mission, random.Random], Any] = field(
        default_factory=dict)
    wait_start: bool = False
    sources: Mapping[str, str] = field(default_factory=dict)
    budgets: Budgets | None = None


@dataclass(frozen=True)
class Overruns:
    """A plugin's calls that overran their budget, over a run.

    Attributes:
        count: How many.
        longest_s: The longest, wall seconds.
        call: The call that took longest (``detect``, ``locate_frames``, ``step``, ...).
        budget_s: Its budget, wall seconds.
    """

    count: int
    longest_s: float
    call: str
    budget_s: float


@dataclass(frozen=True)
class TargetReport:
    """One target at the end of a run.

    Attributes:
        name: The target.
        data_s: Seconds of data gathered, by kind.
        estimates: The batch estimate of each kind's data, (x, y, predicted 2DRMS), or None.
        errors_m: Each estimate's horizontal distance from the ground truth (the vehicle's
            true position averaged over the data's times).
        observations: How many observations each kind holds.
    """

    name: str
    data_s: Mapping[str, float]
    estimates: Mapping[str, tuple[float, float, float] | None]
    errors_m: Mapping[str, float | None]
    observations: Mapping[str, int]


@dataclass(frozen=True)
class RunResult:
    """What a run did.

    Attributes:
        success: The mission reached a final phase by its own transitions within its time
            limit, with every kind of data gathered.
        reason: Why not, or what completed.
        final_phase: The phase it ended in.
        duration_s: Simulated time from the first tick to the end.
        mission_time_s: Time from the first tick to the final phase (None if never).
        phases: Each phase visited, in order, with its entry and exit times.
        changes: Every phase change.
        targets: Each target's report.
        faults: Faults by plugin, overruns included.
        wall_s: Wall-clock seconds the run took.
        interrupted: Stopped by Ctrl-C.
        operator: Every operator command and what came of it.
        aborted: The operator aborted the mission.
        overruns: The plugins whose calls overran their budget (counted in ``faults`` too).
        suspended: Per phase, the seconds of it the mission did not fly, by why (see
            :func:`~alligatr.engine.core.suspension`): the link lost, the pilot flying, the
            operator's hover.
    """

    success: bool
    reason: str
    final_phase: str
    duration_s: float
    mission_time_s: float | None
    phases: tuple[tuple[str, float, float], ...]
    changes: tuple[Change, ...]
    targets: tuple[TargetReport, ...]
    faults: Mapping[str, int]
    wall_s: float
    interrupted: bool = False
    operator: tuple[Record, ...] = ()
    aborted: bool = False
    overruns: Mapping[str, Overruns] = field(default_factory=dict)
    suspended: Mapping[str, Mapping[str, float]] = field(default_factory=dict)


def _seeded(seed: int, what: str) -> random.Random:
    """An independent generator per part: str seeds are hashed with SHA-512, not hash()."""
    return random.Random(f"alligatr:{seed}:{what}")


class SimulatedRun:
    """The mission in a simulated world: on the mock vehicle, or on a live one.

    With the mock (``RunOptions.vehicle``, the default) everything is simulated and stepped
    by the run, as fast as the CPU allows. With a live vehicle (``mavlink``: an autopilot,
    real or simulated) the run follows the autopilot's clock, and the simulated cameras see
    the simulated ground vehicles from the pose the autopilot reports, so a whole mission
    flies on ArduPilot SITL, :class:`~alligatr.sim.autopilot.SimAutopilot` or a real copter
    over an empty field.

    Args:
        mission: The loaded mission.
        options: How to run.
        registry: Where plugins come from.
        on_change: Called with every phase change as it happens.
        on_fault: Called with every plugin fault as it happens, one line.
        on_tick: Called after every planner tick with the engine's decision.
        on_event: Called with each line the vehicle reports (mode changes, refusals, link).
        on_operator: Called with each operator command once it is carried out or refused.
        plugin_clock: What plugin calls are timed on, seconds (:func:`time.perf_counter`; a
            test hands in a clock its plugins move, so an overrun is certain and instant).

    Attributes:
        budgets: How long each plugin call may take (``RunOptions.budgets``, or a tick).
        inbox: Where operator commands go (:class:`~alligatr.operator.Inbox`, thread-safe):
            the terminal's; a vehicle's own (a ground station's) come from the vehicle.

    Raises:
        PluginError: A plugin the mission names cannot be built.
    """

    def __init__(self, mission: Mission, options: RunOptions | None = None,
                 registry: Registry | None = None, *,
                 on_change: Callable[[Change, SimulatedRun], None] | None = None,
                 on_fault: Callable[[str], None] | None = None,
                 on_tick: Callable[[Decision, SimulatedRun], None] | None = None,
                 on_event: Callable[[str], None] | None = None,
                 on_operator: Callable[[Record], None] | None = None,
                 plugin_clock: Callable[[], float] = time.perf_counter) -> None:
        from alligatr.perception.camera import CameraModel
        from alligatr.sim.detections import DetectionsCamera

        self.mission = mission
        self.options = options or RunOptions()
        self.registry = registry or Registry()
        self.on_change = on_change
        self.on_fault = on_fault
        self.on_tick = on_tick
        self.on_event = on_event
        self.on_operator = on_operator
        self.inbox = Inbox()
        self.operator_log: list[Record] = []
        self._aborted_at: float | None = None
        self._armed_seen = False
        self._disarmed_at: float | None = None
        self._next_telemetry = -math.inf
        self._fault_texts: dict[str, tuple[float, int]] = {}
        o = self.options
        extra = {"seed": o.seed} if o.vehicle == "mock" else {}
        self.vehicle = self._build_named("vehicles", o.vehicle, {**extra, **o.vehicle_params})
        # A simulated vehicle is stepped by the run; a live one (an autopilot) keeps its own
        # clock, which the run follows.
        self.live = not (hasattr(self.vehicle, "advance") and hasattr(self.vehicle, "truth"))
        # The vehicle's optional hooks the tick calls every time, looked up once.
        self._vehicle_requests = getattr(self.vehicle, "operator_requests", None)
        self._vehicle_telemetry = getattr(self.vehicle, "telemetry", None)
        self._vehicle_failure = getattr(self.vehicle, "failure", None)
        self._vehicle_cause = getattr(self.vehicle, "cause", None)
        self._failure = ""  # the vehicle's word that the flight cannot go on
        self._stopped = ""  # why the loop stopped: home, landed, limit, aborted, failure
        self.world = self._world()
        self.budgets = o.budgets or Budgets.per_tick(mission.planner.rate_hz)
        self.overruns: dict[str, Overruns] = {}
        # Per phase, suspended seconds by kind (RunResult.suspended), and the last tick's time.
        self._suspended: dict[str, dict[str, float]] = {}
        self._last_tick_s: float | None = None
        self._untold: list[Fault] = []  # overruns since the last tick, told at the tick
        # each call's overruns not yet told: (when the last was told, how many since, longest)
        self._overrun_texts: dict[str, tuple[float, int, float]] = {}
        self._suspect: tuple[Fault, int] | None = None  # an overrun while the mission flew
        self._stall = ""  # the overrun the copter left GUIDED during, for the summary
        self._was_guided = False  # the vehicle took the engine's setpoints at the last tick
        motions = {name: _TimedMotion(p.motion.name, self._build(p.motion),
                                      self.budgets.motion_s, plugin_clock,
                                      lambda: self.time_us / _US, lambda f: self._faults([f]))
                   for name, p in mission.phases.items()}
        self.tracker = Tracker(mission)
        self.engine = Engine(mission, motions, self.tracker)
        self.cameras: dict[str, CameraModel] = {}
        self.pipelines: dict[str, SensorPipeline] = {}
        self.sim_cameras: dict[str, Any] = {}
        for name, sensor in mission.sensors.items():
            model = CameraModel.from_sensor(sensor)
            if o.camera == "render":
                model = model.scaled(*RENDER_SIZE)
            self.cameras[name] = model
            detectors = [(r.name, self._build(r)) for r in sensor.detectors]
            localizers = [(r.name, self._build(r)) for r in mission.localizers_for(name)]
            self.pipelines[name] = SensorPipeline(name, model, detectors, localizers,
                                                  budgets=self.budgets, clock=plugin_clock)
            kinds = {r.name for r in sensor.detectors}
            self.sim_cameras[name] = DetectionsCamera(
                name, model, _seeded(o.seed, f"camera:{name}"),
                detection_failure=o.detection_failure, false_positive=o.false_positive,
                marker_side_m=_marker_side(mission),
                markers="aruco" in kinds or not kinds - {"blob"},
                blobs="blob" in kinds or not kinds - {"aruco"})
        if o.camera == "capture":
            unknown = sorted(set(o.sources) - set(mission.sensors))
            if unknown or not o.sources:
                raise ValueError(f"capture needs a source for a sensor of the mission "
                                 f"({', '.join(mission.sensors)}), not {unknown or 'none'}")
            if not self.live:
                raise ValueError("capture flies with a live vehicle: real frames come at the "
                                 "wall clock's pace, which a simulated one does not keep")
        self._renderer: Any = None
        self._captures: dict[str, tuple[Any, Any]] = {}
        # capture: the reported pose at every frame time of the run's clock, to give each
        # real frame the pose nearest its capture
        self._poses: list[tuple[float, VehicleAttitude]] = []
        self._capture_notes: list[str] = []
        self._capture_failed: set[str] = set()
        self._frames: list[tuple[int, str, list[Detection], VehicleAttitude]] = []
        self._truth: dict[str, list[tuple[float, float, float]]] = {
            n: [] for n in mission.targets}
        self.faults: dict[str, int] = {}
        self.time_us = self._start_us = 0

    @property
    def start_s(self) -> float:
        """When the run's first tick was, on its clock (0, or the autopilot's clock then)."""
        return self._start_us / _US

    # -- building

    def _build(self, ref: PluginRef) -> Any:
        info = self.registry.find(ref.kind, ref.name, ref.distribution)
        return self.registry.build(info, ref.params)

    def _build_named(self, kind: str, name: str, params: Mapping[str, Any]) -> Any:
        """A plugin from parameters in SI units (the command line's, not a mission's)."""
        from alligatr.mission.schema import resolve_params

        info = self.registry.find(kind, name)
        cls = self.registry.load(info)
        try:
            return self.registry.build(info, resolve_params(cls.params_schema, dict(params)))
        except ValueError as exc:
            raise PluginError(f"{name}: {exc}", kind=kind, name=name,
                              distribution=info.distribution) from exc

    def _world(self) -> Any:
        from alligatr.sim.world import World

        rng = _seeded(self.options.seed, "world")
        spec = self.options.world
        if callable(spec):
            return spec(self.mission, rng)
        f = self.mission.field
        targets = sorted(self.mission.targets.values(), key=lambda t: t.index)
        return World.random(f.width_m, f.length_m, [(t.name, t.marker) for t in targets], rng,
                            **dict(spec))

    # -- the loop

    def run(self) -> RunResult:
        """Fly until the mission ends and the drone is home (or the time runs out)."""
        wall0 = time.monotonic()
        o = self.options
        tick_us = round(_US / self.mission.planner.rate_hz)
        frame_us = {n: round(_US / s.rate_hz) for n, s in self.mission.sensors.items()}
        finished_at: float | None = None
        interrupted = False
        try:
            # A live vehicle connects and is checked, the cameras open, the operator says
            # start (with wait_start), and only then does it arm and take off: nothing that
            # can fail before the flight fails with the propellers turning.
            connect = getattr(self.vehicle, "connect", None)
            launch = getattr(self.vehicle, "launch", None)
            if connect is not None and launch is not None:
                connect(self.mission)  # VehicleError: nothing answers, a refusal
            else:
                self.vehicle.start(self.mission)
            if o.camera == "capture":
                self._open_captures()  # CaptureError: a camera that will not open
            if o.wait_start:
                self._wait_for_start()
                if self._aborted_at is not None:  # aborted before it flew
                    return self._result(time.monotonic() - wall0, None, False)
            if connect is not None and launch is not None:
                launch()
            self._status(f"alligatr: {self.mission.name} flying, phase {self.engine.phase}")
            start_us = round(self.vehicle.time_s * _US) if self.live else 0
            next_frame = dict.fromkeys(frame_us, start_us)
            next_tick = last_us = self.time_us = self._start_us = start_us
            limit_us = start_us + round((self.mission.mission_time_s + HOME_GRACE_S) * _US)
            while True:
                now_us = min(next_tick, *next_frame.values())
                if now_us > last_us:
                    self._advance(now_us - last_us)
                    last_us = now_us
                self.time_us = now_us
                due = [name for name, at in next_frame.items() if at == now_us]
                if due:
                    self._frames_at(due, now_us)
                    for name in due:
                        next_frame[name] += frame_us[name]
                if next_tick == now_us:
                    over = self._tick(now_us)
                    next_tick += tick_us
                    if self.engine.finished and finished_at is None:
                        finished_at = now_us / _US
                    if finished_at is not None and self._home():
                        self._stopped = "home"
                    elif over:
                        self._stopped = "failure" if self._failure else "landed"
                    elif now_us >= limit_us:
                        self._stopped = "limit"
                    elif (self._aborted_at is not None
                            and now_us / _US - self._aborted_at > HOME_GRACE_S):
                        self._stopped = "aborted"
                    if self._stopped:
                        break
                    if o.speed is not None and not self.live:
                        self._pace(wall0, now_us, o.speed)
            self._fault_counts()
            self._leave()
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt) and not plugins_fault(exc):
                interrupted = True  # the operator's Ctrl-C, or a termination signal
                self._emergency("interrupted")
                # A plugin call it cut short had run past its budget: the stall it ended.
                self._faults(overruns_cut_short(exc))
                if self._untold:
                    self._tell_overruns()
            else:
                self._emergency(f"the run failed ({type(exc).__name__})")
                if isinstance(exc, (SystemExit, KeyboardInterrupt)):
                    # Out of the vehicle plugin (the others' are contained as faults): it
                    # cannot end the run as a success, nor pass for the operator's Ctrl-C.
                    raise VehicleError(f"the vehicle plugin ended the run: "
                                       f"{describe_exception(exc)}") from exc
                raise
        finally:
            self.vehicle.close()  # first: its stream and watchdog stop with it
            for source, worker in self._captures.values():
                worker.close()
                source.close()
        return self._result(time.monotonic() - wall0, finished_at, interrupted)

    def _wait_for_start(self) -> None:
        """Before the launch: carry out operator commands until ``start`` (or ``abort``).

        Requests that came with the start, after it, wait for the first tick.
        """
        self._status(f"alligatr: {self.mission.name} ready: send start")
        while True:
            self._drain_events()
            requests = self._requests()
            for i, request in enumerate(requests):
                if request.command in ("start", "abort"):
                    if request.command == "start":
                        self._record(request, 0.0, True, "starting the mission")
                        for later in requests[i + 1:]:
                            self.inbox.put(later)
                    else:
                        self._aborted_at = 0.0
                        self._record(request, 0.0, True, "aborted before the start")
                        for later in requests[i + 1:]:
                            self._record(later, 0.0, False, "the mission has been aborted")
                    return
                self._record(request, 0.0, False, "waiting for start: nothing is flying yet")
            self.inbox.wait(0.05)

    def _leave(self) -> None:
        """The run is over: a live vehicle still flying for it is left in its on-crash mode.

        Nobody will command it any more; the autopilot's own position hold (LOITER) keeps it
        where it is, over the pad at the mission's end, for the pilot's landing.
        """
        finish = getattr(self.vehicle, "finish", None) if self.live else None
        if finish is not None:
            finish()
            self._drain_events()

    def _requests(self) -> list[Request]:
        """The operator's commands: the terminal's, then the vehicle's (ground stations')."""
        own = self._vehicle_requests
        return self.inbox.take() + (own() if own is not None else [])

    def _record(self, request: Request, now: float, accepted: bool, outcome: str) -> None:
        record = Record(now - self._start_us / _US, request.command, request.source, accepted,
                        outcome, self.engine.phase)
        self.operator_log.append(record)
        if request.reply is not None:
            request.reply(accepted, outcome)
        verdict = "done" if accepted else "refused"
        self._status(f"alligatr: {request.command} {verdict}: {outcome}",
                     "info" if accepted else "warning")
        if self.on_operator is not None:
            self.on_operator(record)

    def _operate(self, now: float, state: Any) -> bool:
        """Carry out the operator commands that came since the last tick; whether any did."""
        requests = self._requests()
        for request in requests:
            accepted, outcome = self._carry_out(request.command, state)
            self._record(request, now, accepted, outcome)
            if accepted and request.command == "abort":
                self._aborted_at = now
        return bool(requests)

    def _carry_out(self, command: str, state: Any) -> tuple[bool, str]:
        """One operator command: (carried out, what it did or why not)."""
        engine, vehicle = self.engine, self.vehicle
        if self._aborted_at is not None:
            return False, "the mission has been aborted"
        if command == "start":
            return False, "the mission is flying already"
        if command == "hover":
            why = engine.suspended(self.time_us / _US, state)
            if why:
                return False, f"nothing to hold: {why}"
            if engine.hovering is not None:
                return False, "hovering already: resume to go on"
            hold = engine.hover(state)
            return True, (f"holding at ({hold.x_m:.1f}, {hold.y_m:.1f}, {hold.z_m:.1f}) m, "
                          "the mission paused: resume to go on")
        if command == "resume":
            if state is not None and not state.guided:
                resume = getattr(vehicle, "resume", None)
                if resume is None or not resume():
                    return False, (f"the copter is in {state.mode}: switch it to GUIDED, "
                                   "then resume")
                engine.resume()
                return True, f"back in GUIDED: the mission goes on in {engine.phase}"
            if engine.resume():
                return True, f"the mission goes on in {engine.phase}"
            return False, "nothing to resume: the mission is flying"
        if command in ("abort", "manual"):
            hand_over = getattr(vehicle, "abort" if command == "abort" else "release", None)
            why = hand_over() if hand_over is not None else "this vehicle cannot"
            if why:
                return False, why
            engine.resume()  # a hover ends with the hand-over
            operator = self.mission.operator
            if command == "abort":
                return True, (f"the autopilot has it in {operator.abort_mode}: "
                              + ("back to the pad and land" if operator.abort_mode == "RTL"
                                 else "landing where it is"))
            return True, (f"the pilot has it in {operator.manual_mode}: GUIDED and resume to "
                          "give it back")
        return False, f"unknown command {command!r}"

    def _status(self, text: str, severity: str = "info") -> None:
        status = getattr(self.vehicle, "status", None)
        if status is not None:
            status(text, severity)

    def _telemetry(self, now: float) -> None:
        """The mission's state as NAMED_VALUE_FLOATs, once a second (docs/flying.md)."""
        send = self._vehicle_telemetry
        if send is None or now < self._next_telemetry:
            return
        self._next_telemetry = now + TELEMETRY_PERIOD_S
        engine, mission = self.engine, self.mission
        focus = mission.targets.get(engine.focus) if engine.focus is not None else None
        values = {"phase": float(list(mission.phases).index(engine.phase)),
                  "focus": float(focus.index + 1 if focus is not None else 0),
                  "hover": float(engine.hovering is not None),
                  "elapsed": engine.mission_elapsed_s,
                  "joint": self.tracker.joint_s}
        for name, track in self.tracker.tracks.items():
            key = f"t{mission.targets[name].index + 1}"
            values[f"{key}_coarse"] = track.data_s["coarse"]
            values[f"{key}_fine"] = track.data_s["fine"]
            if track.x_m is not None and track.y_m is not None:
                values[f"{key}_x"], values[f"{key}_y"] = track.x_m, track.y_m
        send(values)

    def _drain_events(self) -> None:
        for line in self.vehicle.events():
            if self.on_event is not None:
                self.on_event(line)

    def _emergency(self, why: str) -> None:
        """A live vehicle's last act when the run ends badly (see MavlinkVehicle.emergency)."""
        emergency = getattr(self.vehicle, "emergency", None) if self.live else None
        if emergency is not None:
            emergency(why)
            self._drain_events()

    def _open_captures(self) -> None:
        """Start each sensor's camera and its detection worker (``camera="capture"``).

        Frames are stamped with the vehicle's clock (the autopilot's) the moment they are
        grabbed; a detector runs in its own thread on the newest frame, so a slow one skips
        frames instead of stalling the planner (:mod:`alligatr.capture`).
        """
        from alligatr.perception.capture import CaptureSource, DetectionWorker

        for sensor, spec in self.options.sources.items():
            model = self.cameras[sensor]
            source = CaptureSource(spec, sensor=sensor, clock=lambda: self.vehicle.time_s,
                                   size=(model.width_px, model.height_px))
            source.start()  # CaptureError: the camera cannot be opened
            worker = DetectionWorker(source, self._detector_for(sensor))
            worker.start()
            self._captures[sensor] = (source, worker)

    def _detector_for(self, sensor: str) -> Callable[[Frame], tuple[list[Detection],
                                                                     list[Fault]]]:
        """``sensor``'s detectors, fitting its camera model to the frames' real size first."""
        pipeline = self.pipelines[sensor]

        def detect(frame: Frame) -> tuple[list[Detection], list[Fault]]:
            height, width = frame.image.shape[:2]
            model = pipeline.camera
            if (model.width_px, model.height_px) != (width, height):
                pipeline.camera = self.cameras[sensor].scaled(width, height)
                self._capture_notes.append(
                    f"{sensor}: frames are {width} x {height}, not the mission's "
                    f"{model.width_px} x {model.height_px}: the camera model is scaled to "
                    "them (calibrate at this size for the best estimates)")
            return pipeline.detect(frame)
        return detect

    def _captured(self) -> dict[str, list[tuple[list[Detection], VehicleAttitude, float]]]:
        """The detections the workers made since the last tick, each with its frame's pose."""
        by_sensor: dict[str, list[tuple[list[Detection], VehicleAttitude, float]]] = {}
        for line in self._capture_notes[:]:
            self._capture_notes.remove(line)
            self._fault_line(f"capture.{line}")
        times = [t for t, _ in self._poses]
        for sensor, (source, worker) in self._captures.items():
            if source.error and sensor not in self._capture_failed:
                self._capture_failed.add(sensor)
                self._fault_line(f"capture.{sensor}: {source.error}")
            frame_s = 1.0 / self.mission.sensors[sensor].rate_hz
            for r in worker.drain():
                self._faults(r.faults)
                if not r.detections or not times:
                    continue
                i = bisect.bisect_left(times, r.time_s)
                near = min((k for k in (i - 1, i) if 0 <= k < len(times)),
                           key=lambda k: abs(times[k] - r.time_s))
                if abs(times[near] - r.time_s) > max(2.0 * frame_s, _POSE_GAP_S):
                    continue  # no pose of that moment (before the flight, or long ago)
                by_sensor.setdefault(sensor, []).append(
                    (list(r.detections), self._poses[near][1], r.time_s))
        del self._poses[:-_POSE_HISTORY]
        return by_sensor

    def _advance(self, dt_us: int) -> None:
        dt = dt_us / _US
        if self.live:  # the autopilot's clock runs by itself: wait for it
            until = (self.time_us + dt_us) / _US
            while self.vehicle.time_s < until:
                time.sleep(_POLL_S)
        else:
            self.vehicle.advance(dt)
        self.world.step(dt)

    def _pace(self, wall0: float, now_us: int, speed: float) -> None:
        ahead = now_us / _US / speed - (time.monotonic() - wall0)
        if ahead > 0:
            time.sleep(ahead)

    def _home(self) -> bool:
        state = self.vehicle.state()
        if state is None:
            return False
        hx, hy = self.mission.field.home_m
        return math.hypot(state.x_m - hx, state.y_m - hy) <= HOME_RADIUS_M and math.hypot(
            state.vx_mps, state.vy_mps) < 0.2

    def _frames_at(self, sensors: Sequence[str], now_us: int) -> None:
        """The frames the ``sensors`` take at ``now_us``: one pose for all of them.

        The cameras are triggered together, so they share the drone's true pose and the
        autopilot's one report of it (its attitude noise drawn once for that instant).
        """
        state = self.vehicle.state()
        if state is None:
            return
        now = now_us / _US
        # A live vehicle's cameras see the simulated world from where its autopilot says it
        # is: the pose it reports is the only one there is.
        truth = (self.vehicle.truth() if not self.live else
                 (state.x_m, state.y_m, max(state.z_m, 0.0), state.roll_rad, state.pitch_rad,
                  state.yaw_rad))
        pose = state.attitude()
        if self.options.camera == "capture":
            if not self._poses or state.time_s > self._poses[-1][0]:
                self._poses.append((state.time_s, pose))  # stamped when it was measured
            return
        for sensor in sensors:
            if self.options.camera == "render":
                detections = self._render_detections(sensor, now, truth)
            else:
                detections = self.sim_cameras[sensor].frame(now, truth, self.world.vehicles)
            self._frames.append((now_us, sensor, detections, pose))

    def _render_detections(self, sensor: str, now: float, truth: Sequence[float]
                           ) -> list[Detection]:
        import numpy as np

        from alligatr.sim.render import Renderer, camera_rotation
        from alligatr.sim.scene import alligatr_scene

        if self._renderer is None:
            self._renderer = Renderer(alligatr_scene(self.options.seed))
            self._render_rng = np.random.default_rng(self.options.seed)
        scene = self._renderer.scene
        looks = {v.marker_id: v for v in scene.vehicles}
        drawn = []
        for i, v in enumerate(self.world.vehicles):
            look = looks.get(v.marker_id) or scene.vehicles[i % len(scene.vehicles)]
            drawn.append(look.moved(v.x_m, v.y_m, v.heading_rad))
        model = self.cameras[sensor]
        x, y, z, roll, pitch, yaw = truth
        rotation = camera_rotation(roll, pitch, yaw)
        mount = model.mount_rotation
        r_world_to_cam = mount.T @ rotation
        image = self._renderer.render(model.camera_matrix, model.dist_coeffs,
                                      (model.width_px, model.height_px), (x, y, max(z, 0.05)),
                                      r_world_to_cam, self._render_rng, vehicles=drawn).image
        detections, faults = self.pipelines[sensor].detect(Frame(image, now, sensor))
        self._faults(faults)
        return detections

    def _tick(self, now_us: int) -> bool:
        """One planner tick; whether the run is over (landed and disarmed, or failed)."""
        now = now_us / _US
        frames, self._frames = self._frames, []
        by_sensor = self._captured() if self._captures else {}
        for at_us, sensor, detections, pose in frames:
            if detections:
                by_sensor.setdefault(sensor, []).append((detections, pose, at_us / _US))
        placed: list[Observation] = []
        for sensor, batch in by_sensor.items():  # one batched call per sensor and localizer
            observations, faults = self.pipelines[sensor].locate_frames(batch)
            self._faults(faults)
            placed.extend(observations)
        placed.sort(key=lambda o: o.time_s)  # stable: a frame's observations keep their order
        self.tracker.add(placed)
        if not self._captures:  # the simulated vehicles are the truth; real ones have none
            for v in self.world.vehicles:
                self._truth.setdefault(v.name, []).append((now, v.x_m, v.y_m))
        state = self.vehicle.state()
        if self._operate(now, state):
            state = self.vehicle.state()  # a hand-over changes the mode
        decision = self.engine.tick(now, state)
        since, self._last_tick_s = self._last_tick_s, now
        if decision.suspended and since is not None:
            kinds = self._suspended.setdefault(decision.phase, {})
            kind = suspension(decision.suspended)
            kinds[kind] = kinds.get(kind, 0.0) + (now - since)
        if self._untold:  # before the vehicle's events: what a stall made it do comes after
            self._tell_overruns()
        if self._suspect is not None:
            self._left_during_stall(state)
        self._was_guided = state is not None and state.guided
        if decision.setpoint is not None and self._aborted_at is None:
            self.vehicle.command(decision.setpoint)
        self._drain_events()
        if self._vehicle_failure is not None and not self._failure:
            self._failure = self._vehicle_failure()
            if self._failure:
                self._drain_events()
        for line in decision.faults:
            self._fault_line(line)
        for change in decision.changes:
            focus = f" ({change.focus})" if change.focus else ""
            self._status(f"alligatr: {change.source} -> {change.dest}{focus}")
            if self.on_change is not None:
                self.on_change(change, self)
        self._telemetry(now)
        if self.on_tick is not None:
            self.on_tick(decision, self)
        if self._failure:
            return True
        if state is None:
            return False
        if state.armed:
            self._armed_seen, self._disarmed_at = True, None
            return False
        if not self._armed_seen:
            return False
        if self._disarmed_at is None:
            self._disarmed_at = now
        # Disarmed on the ground for a second: it has landed (one report is not enough).
        return now - self._disarmed_at >= LANDED_FOR_S

    def _faults(self, faults: Sequence[Fault]) -> None:
        """Count ``faults`` and tell them; overruns are told at the next tick."""
        for f in faults:
            self.faults[f.plugin] = self.faults.get(f.plugin, 0) + 1
            if f.took_s is None or f.budget_s is None:
                self._fault_line(f"{f.plugin}.{f.stage}: {f.message}")
                continue
            seen = self.overruns.get(f.plugin)
            if seen is None or f.took_s > seen.longest_s:
                self.overruns[f.plugin] = Overruns((seen.count if seen else 0) + 1, f.took_s,
                                                   f.stage, f.budget_s)
            else:
                self.overruns[f.plugin] = replace(seen, count=seen.count + 1)
            self._untold.append(f)

    def _tell_overruns(self) -> None:
        """The overruns since the last tick: each call's first, then a count every 10 s.

        One while the mission had the copter is watched until the next tick: a live vehicle
        that leaves GUIDED meanwhile (its watchdog, when the planner's setpoints stop) left
        during the stall (:meth:`_left_during_stall`).
        """
        untold, self._untold = self._untold, []
        now = self.time_us / _US
        for f in untold:
            key = f"{f.plugin}.{f.stage}"
            last, count, longest = self._overrun_texts.get(key, (-math.inf, 0, 0.0))
            if now - last >= FAULT_TEXT_PERIOD_S:
                more = (f" ({count} more since the last, the longest {format_s(longest)} s)"
                        if count else "")
                self._fault_line(f"{key}: {f.message}{more}")
                self._overrun_texts[key] = (now, 0, 0.0)
            else:
                self._overrun_texts[key] = (last, count + 1, max(longest, f.took_s or 0.0))
        if self._was_guided and not self._stall:
            worst = max(untold, key=lambda f: f.took_s or 0.0)
            if self._suspect is None or (worst.took_s or 0.0) > (self._suspect[0].took_s or 0.0):
                self._suspect = (worst, 0)

    def _left_during_stall(self, state: Any) -> None:
        """The copter left GUIDED within a tick of an overrun: say so, keep it for the summary.

        ``state`` is the one the tick read: the next tick's shows a hand-over made while the
        tick's motion stalled. (Never one read for this alone: a simulated vehicle's
        reports draw from its generator, and the run would no longer be the seed's.) The
        overrun is the cause when the vehicle's watchdog took the copter (its own event and
        :meth:`cause` say so); if the pilot did, it is what they saw.
        """
        assert self._suspect is not None
        f, ticks = self._suspect
        if state is None or state.guided:
            self._suspect = None if ticks >= 1 else (f, ticks + 1)
            return
        self._suspect = None
        took_s, budget_s = f.took_s or 0.0, f.budget_s or 0.0  # (an overrun has both)
        kind = _KINDS.get(f.stage, "plugin")
        self._stall = (f"the {kind} {f.plugin!r} overran its {budget_s:g} s budget by "
                       f"{format_s(took_s - budget_s)} s ({f.stage} took {format_s(took_s)} s)")
        line = (f"{f.plugin}.{f.stage}: the planner waited {format_s(took_s)} s for it, and "
                f"the copter left GUIDED for {state.mode} meanwhile: switch it back to GUIDED "
                "and resume to give it back to the mission")
        if self.on_fault is not None:
            self.on_fault(line)
        self._status(f"fault {line}", "warning")  # never held back by the count of faults

    def _fault_line(self, line: str) -> None:
        if self.on_fault is not None:
            self.on_fault(line)
        # To the ground stations: a plugin's first fault, then a count at most every 10 s.
        plugin = line.split(":", 1)[0]
        now = self.time_us / _US
        last, count = self._fault_texts.get(plugin, (-math.inf, 0))
        if now - last >= FAULT_TEXT_PERIOD_S:
            more = f" (+{count} since)" if count else ""
            self._status(f"fault {line}{more}", "warning")
            self._fault_texts[plugin] = (now, 0)
        else:
            self._fault_texts[plugin] = (last, count + 1)

    def _fault_counts(self) -> None:
        """At the end: the faults the ground stations have not been told of, counted."""
        if self._untold:
            self._tell_overruns()
        for plugin, (_, count) in self._fault_texts.items():
            if count:
                self._status(f"fault {plugin}: {count} more since the last", "warning")
        self._fault_texts.clear()
        for call, (_, count, longest) in self._overrun_texts.items():
            if count:
                self._status(f"fault {call}: {count} more overruns since the last, the "
                             f"longest {format_s(longest)} s", "warning")
        self._overrun_texts.clear()

    # -- the result

    def _result(self, wall_s: float, finished_at: float | None,
                interrupted: bool) -> RunResult:
        engine, mission = self.engine, self.mission
        end = self.time_us / _US
        start = self._start_us / _US  # 0, or the autopilot's clock when a live run began
        phases: list[tuple[str, float, float]] = []
        entered, current = start, mission.initial
        for c in engine.changes:
            phases.append((c.source, entered, c.time_s))
            entered, current = c.time_s, c.dest
        phases.append((current, entered, end))
        reports = tuple(self._target_report(name) for name in self.tracker.order)
        faults = dict(self.faults)
        for plugin, count in engine.faults.items():
            faults[plugin] = faults.get(plugin, 0) + count
        timed_out = any(c.safety and c.reason == "time_limit" for c in engine.changes)
        gathered = self.tracker.all_localized() and (
            self.tracker.joint_s >= mission.collection.joint_s)
        cause = self._vehicle_cause() if self._vehicle_cause is not None else ""
        if cause and self._stall:  # the copter is still not the mission's
            cause = f"{self._stall}; then {cause}"
        besides = f"; {cause}" if cause else ""
        if interrupted:
            success, reason = False, f"interrupted in {engine.phase}"
        elif self._failure:
            success, reason = False, f"{self._failure}, in {engine.phase}"
        elif self._aborted_at is not None:
            success, reason = False, f"aborted by the operator in {engine.phase}"
        elif finished_at is None and self._stopped == "landed":
            success, reason = False, (f"landed in {engine.phase}, before the mission was done: "
                                      + (cause or "the copter was disarmed"))
        elif finished_at is None and self._stopped == "limit":
            success, reason = False, (
                f"out of time in {engine.phase}: the run's limit passed (the mission's "
                f"{mission.mission_time_s:g} s and {HOME_GRACE_S:g} s to fly home){besides}")
        elif finished_at is None:
            success, reason = False, f"never reached a final phase (last: {engine.phase}){besides}"
        elif timed_out:
            success, reason = False, ("the time limit ended the mission before it was done"
                                      + besides)
        elif not gathered:
            success, reason = False, f"reached {engine.phase} without all the data"
        else:
            success, reason = True, f"complete in {finished_at - start:.1f} s, all data gathered"
        if finished_at is not None:
            finished_at -= start
        return RunResult(success, reason, engine.phase, end - start, finished_at, tuple(phases),
                         tuple(engine.changes), reports, faults, wall_s, interrupted,
                         tuple(self.operator_log), self._aborted_at is not None,
                         dict(self.overruns),
                         {phase: dict(kinds) for phase, kinds in self._suspended.items()})

    def _target_report(self, name: str) -> TargetReport:
        from alligatr.tracking import estimate_moving, estimate_stationary

        track = self.tracker.tracks[name]
        truth = self._truth.get(name, [])
        estimates: dict[str, tuple[float, float, float] | None] = {}
        errors: dict[str, float | None] = {}
        for kind in KINDS:
            estimates[kind], errors[kind] = None, None
            where, episode = _longest_stop(track.collected[kind], truth)
            if episode:  # data taken while the target stood still: the seed's model
                est = estimate_stationary(episode, solver="irls")
                at = where
            else:  # it never stood still: where it was at the end of the longest run
                episode = _longest_episode(track.collected[kind])
                if not episode:
                    continue
                est = estimate_moving(episode, solver="irls")
                at = _truth_at(truth, episode[-1].time_s)
            if est is None:
                continue
            estimates[kind] = (est.x_m, est.y_m, est.two_drms_m)
            if at is not None:  # no truth for vehicles seen by real cameras
                errors[kind] = math.hypot(est.x_m - at[0], est.y_m - at[1])
        return TargetReport(name, dict(track.data_s), estimates, errors,
                            {k: len(track.collected[k]) for k in KINDS})


#: The kind of plugin each call belongs to, for a person.
_KINDS = {"detect": "detector", "locate": "localizer", "locate_frames": "localizer",
          "accepts": "localizer", "start": "motion", "step": "motion", "stop": "motion"}


class _TimedMotion:
    """A phase's motion primitive as the engine sees it: each call timed against its budget.

    The engine reads no clock, so the runner times the primitive here, around each call the
    engine makes; what the call returns or raises passes through to the engine as it came
    (the engine contains it). An overrun goes to ``overran``, stamped with the run's ``now``.
    Anything else is the primitive's own (its attributes, as a test reads them).
    """

    def __init__(self, name: str, plugin: Any, budget_s: float, clock: Callable[[], float],
                 now: Callable[[], float], overran: Callable[[Fault], None]) -> None:
        self._name, self._plugin, self._budget_s = name, plugin, budget_s
        self._clock, self._now, self._overran = clock, now, overran

    def __getattr__(self, attribute: str) -> Any:
        plugin = self.__dict__.get("_plugin")  # (none yet in a copy being made)
        if plugin is None:
            raise AttributeError(attribute)
        return getattr(plugin, attribute)

    def _timed(self, call: str, *args: Any) -> Any:
        result, error, overrun = call_timed(self._clock, self._budget_s, self._name, call,
                                            self._now(), getattr(self._plugin, call), *args)
        if overrun is not None:
            self._overran(overrun)
        if error is not None:
            raise error
        return result

    def start(self, ctx: MotionContext) -> Any:
        return self._timed("start", ctx)

    def step(self, ctx: MotionContext) -> Any:
        return self._timed("step", ctx)

    def stop(self) -> Any:
        return self._timed("stop")


#: Collected observations more than this far apart in time are separate episodes.
EPISODE_GAP_S = 2.0
#: Between two planner ticks a target that moved less than this was standing still.
STILL_M = 1e-6


def _truth_at(truth: Sequence[tuple[float, float, float]], t: float
              ) -> tuple[float, float] | None:
    """The true position at the tick nearest ``t``."""
    if not truth:
        return None
    i = bisect.bisect_left(truth, (t, -math.inf, -math.inf))
    near = min((truth[k] for k in (i - 1, i) if 0 <= k < len(truth)),
               key=lambda p: abs(p[0] - t))
    return near[1], near[2]


def _longest_stop(observations: Sequence[Observation],
                  truth: Sequence[tuple[float, float, float]]
                  ) -> tuple[tuple[float, float] | None, list[Observation]]:
    """The observations made during the target's longest stop, and where it stood.

    A stop is a run of planner ticks over which the true position did not change; an
    observation belongs to the stop whose ticks bracket its time.
    """
    stop_of: list[int] = []  # for each tick interval (i-1, i], its stop's number or -1
    number, previous_still = -1, False
    for k in range(1, len(truth)):
        still = math.hypot(truth[k][1] - truth[k - 1][1],
                           truth[k][2] - truth[k - 1][2]) < STILL_M
        if still and not previous_still:
            number += 1
        stop_of.append(number if still else -1)
        previous_still = still
    groups: dict[int, list[Observation]] = {}
    times = [p[0] for p in truth]
    for o in observations:
        k = bisect.bisect_left(times, o.time_s)
        if 1 <= k < len(truth) and stop_of[k - 1] >= 0:
            groups.setdefault(stop_of[k - 1], []).append(o)
    if not groups:
        return None, []
    best = max(groups, key=lambda g: (len(groups[g]), -g))
    obs = sorted(groups[best], key=lambda o: o.time_s)
    return _truth_at(truth, obs[0].time_s), obs


def _longest_episode(observations: Sequence[Observation]) -> list[Observation]:
    """The longest run of observations without a gap of ``EPISODE_GAP_S``."""
    best: list[Observation] = []
    run: list[Observation] = []
    for o in sorted(observations, key=lambda o: o.time_s):
        if run and o.time_s - run[-1].time_s > EPISODE_GAP_S:
            run = []
        run.append(o)
        if len(run) > len(best):
            best = run
    return best


def _marker_side(mission: Mission) -> float:
    """The marker side the mission's aruco_scale localizer names, else 0.3 m."""
    for sensor in mission.sensors:
        for ref in mission.localizers_for(sensor):
            if ref.name == "aruco_scale" and "marker_size" in ref.params:
                return float(ref.params["marker_size"])
    return 0.3

