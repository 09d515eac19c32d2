"""The flight file's records: one channel per kind, each with its JSON Schema.

A flight file is an MCAP file (https://mcap.dev, the container of ROS 2 bags, opened as it is
by Foxglove and the ``mcap`` tools) whose messages are JSON (``message_encoding: json``) on
the channels below, each with a JSON Schema (``schema encoding: jsonschema``). Every record
carries a sequence number, one counter across all channels (MCAP's ``sequence``), and its
time on the run's clock in nanoseconds (``log_time``: simulated seconds, or the autopilot's
``time_boot_ms`` on a live flight; the wall-clock start is in ``/flight/start``).
``docs/flight-format.md`` is generated from :data:`CHANNELS`.

Numbers that are not finite are written as ``null``. Each ``to_*`` function here turns a run's
object into its record, each ``*_from`` turns a record back, exactly (JSON writes a float's
shortest repr, which reads back to the same float), so a replay sees what the flight saw.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from alligatr.api import Detection, Observation, Setpoint, Sighting, VehicleAttitude, VehicleState
from alligatr.flightdata.writer import DROPOUT, DROPOUT_SCHEMA, DROPOUT_SCHEMA_NAME

__all__ = [
    "CHANNELS",
    "FORMAT",
    "FORMAT_VERSION",
    "attitude_from",
    "camera_from",
    "detection_from",
    "observation_from",
    "plain",
    "setpoint_from",
    "sighting_from",
    "state_from",
    "to_camera",
    "to_sighting",
    "to_state",
]

#: The format's name and version, the first field of the first record. A reader refuses a
#: version it does not know; the version changes only when a record changes meaning.
FORMAT = "alligatr-flight"
FORMAT_VERSION = 1

_NUM = {"type": ["number", "null"]}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_TIME = {"type": "number", "description": "seconds on the run's clock"}


def _obj(description: str, properties: Mapping[str, Any], required: Sequence[str] = (),
         **extra: Any) -> dict[str, Any]:
    return {"type": "object", "description": description, "properties": dict(properties),
            "required": list(required or properties), **extra}


def _d(schema: Mapping[str, Any], description: str) -> dict[str, Any]:
    return {**schema, "description": description}


def _opt(schema: Mapping[str, Any]) -> dict[str, Any]:
    return {"anyOf": [dict(schema), {"type": "null"}]}


def _array(items: Mapping[str, Any], description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": dict(items)}
    if description:
        out["description"] = description
    return out


_BIAS_SIGMAS = {
    "tilt_bias_sigma_rad": _d(_NUM, "one-sigma error of the cameras' tilt lasting the flight, "
                              "per axis (absent in files of alligatr before it: 0)"),
    "heading_bias_sigma_rad": _d(_NUM, "the same of their heading (absent in files of "
                                 "alligatr before it: 0)")}
_POSE = _obj("the drone's pose a frame was placed with (alligatr.api.VehicleAttitude)", {
    "x_m": _NUM, "y_m": _NUM, "altitude_m": _NUM, "roll_rad": _NUM, "pitch_rad": _NUM,
    "yaw_rad": _NUM, "altitude_sigma_m": _NUM, "attitude_sigma_rad": _NUM,
    "position_sigma_m": _d(_NUM, "one-sigma error of x_m and y_m, per axis (absent in files "
                           "of alligatr before it: 0)"),
    **_BIAS_SIGMAS})
_DETECTION = _obj("something a detector found, in pixels (alligatr.api.Detection)", {
    "u_px": _NUM, "v_px": _NUM, "confidence": _NUM, "time_s": _NUM, "sensor": _STR,
    "marker_id": _opt(_INT), "corners_px": _opt(_array(_array(_NUM))),
    "heading_rad": _NUM, "area_px": _NUM})
_OBSERVATION = _obj("a detection placed on the ground (alligatr.api.Observation)", {
    "x_m": _NUM, "y_m": _NUM,
    "covariance_m2": _array(_array(_NUM), "2 x 2, row by row: ((xx, xy), (yx, yy)), m^2"),
    "time_s": _NUM, "sensor": _STR, "marker_id": _opt(_INT), "source": _STR,
    "altitude_error_m": _array(_NUM, "east, north: how far a 1-sigma altimeter error moves it"),
    "heading_rad": _d(_NUM, "the target's heading on the ground, as its marker's top edge "
                      "shows it: its front's direction from east, counter-clockwise; null "
                      "for a blob (absent in files of alligatr before it)"),
    "position_error_m": _d(_NUM, "one-sigma error of the drone's own position, per axis, "
                           "when it placed this (absent in files of alligatr before it: 0)"),
    "attitude_bias_m": _array(_array(_NUM), "east, north: how far one sigma of each lasting "
                              "attitude error moves it (the camera tilted forward, tilted "
                              "right, turned); empty without (absent in files of alligatr "
                              "before it)")},
    required=("x_m", "y_m", "covariance_m2", "time_s", "sensor", "marker_id", "source",
              "altitude_error_m"))
_STATE = _obj("what the vehicle reported of itself (alligatr.api.VehicleState)", {
    "time_s": _NUM, "x_m": _NUM, "y_m": _NUM, "z_m": _NUM, "vx_mps": _NUM, "vy_mps": _NUM,
    "vz_mps": _NUM, "roll_rad": _NUM, "pitch_rad": _NUM, "yaw_rad": _NUM, "armed": _BOOL,
    "mode": _STR, "guided": _BOOL, "battery": _NUM, "altitude_sigma_m": _NUM,
    "attitude_sigma_rad": _NUM, "latitude_deg": _NUM, "longitude_deg": _NUM,
    "ages_s": {"type": "object", "additionalProperties": _NUM,
               "description": "how old each source of the state was, seconds"},
    "position_sigma_m": _d(_NUM, "one-sigma error of x_m and y_m, per axis (absent in files "
                           "of alligatr before it: 0)"),
    **_BIAS_SIGMAS})
_SETPOINT = _obj("a position target, clamped to the geofence (alligatr.api.Setpoint)", {
    "x_m": _NUM, "y_m": _NUM, "z_m": _NUM, "yaw_rad": _NUM, "speed_mps": _NUM,
    "transit": _BOOL})
_TRANSITION = _obj("a transition of the mission, as written", {
    "source": _d(_STR, "the phase it leaves"), "dest": _d(_STR, "the phase it enters"),
    "when": _d(_STR, "its guard, as the mission writes it"),
    "name": _d(_STR, "a safety rule's name, or empty"),
    "safety": _d(_BOOL, "a safety rule or the time limit: taken without a vote")})
_PER_KIND = {"type": "object", "additionalProperties": _NUM,
             "description": "by kind of data: coarse, fine, joint"}

#: Every channel of a flight file: topic -> (schema name, JSON Schema).
CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    "/flight/start": ("alligatr.FlightStart", _obj(
        "the first record: what flew, and how", {
            "format": {"const": FORMAT}, "version": _INT,
            "alligatr": {**_STR, "description": "the version of alligatr that flew"},
            "started_utc": {**_STR, "description": "the wall clock at the start, ISO 8601"},
            "mission": _obj("the mission file", {
                "name": _STR, "path": _STR, "text": _STR,
                "sha256": {**_STR, "description": "of the file's bytes, hex"}}),
            "options": {"type": "object", "description": "the run's options (seed, camera, "
                        "vehicle, vehicle_params, detection_failure, false_positive, speed, "
                        "sources, record_frames_hz)"},
            "plugins": {"type": "object", "additionalProperties": _STR,
                        "description": "each installed distribution with plugins: its version"},
            "cameras": {"type": "object", "description": "each sensor's camera model: "
                        "width_px, height_px, matrix (3 x 3), distortion, mount_rad"},
            "resumed": _d(_opt(_obj("the flight this one resumes", {
                "path": _d(_STR, "its flight file, as given to --resume"),
                "last_sequence": _d(_INT, "its last record read"),
                "time_s": _d(_NUM, "its last complete tick, on the run's clock")})),
                "the flight this one resumes (run --resume), or null"),
        })),
    "/autopilot/params": ("alligatr.AutopilotParams", _obj(
        "the autopilot's parameters the vehicle read (a live flight), once", {
            "time_s": _TIME,
            "params": {"type": "object", "additionalProperties": _NUM,
                       "description": "name -> value, as the autopilot sent them"}})),
    "/sightings": ("alligatr.Sightings", _obj(
        "a planner tick's sightings: each camera's detections at one moment with the pose "
        "they are placed with, in the order they go to the localizers", {
            "tick_s": {**_TIME, "description": "the planner tick that placed them"},
            "sightings": _array(_obj("one camera at one moment (alligatr.api.Sighting)", {
                "sensor": _STR, "time_s": _TIME, "pose": _POSE,
                "detections": _array(_DETECTION),
                "frame": {"type": "null", "description": "always null: frames are on /frame"},
            }, required=("sensor", "time_s", "pose", "detections")))})),
    "/frame": ("foxglove.CompressedImage", _obj(
        "a camera frame (--record-frames), as Foxglove's CompressedImage, with its pose", {
            "timestamp": _obj("the frame's time on the run's clock",
                              {"sec": _d(_INT, "whole seconds"),
                               "nsec": _d(_INT, "and nanoseconds")}),
            "frame_id": {**_STR, "description": "the sensor"},
            "format": {**_STR, "description": "jpeg or png"},
            "data": {**_STR, "contentEncoding": "base64",
                     "description": "the encoded image, base64"},
            "pose": _POSE, "time_s": _TIME})),
    "/observations": ("alligatr.Observations", _obj(
        "a planner tick's observations, in time order (the tracker's input)", {
            "time_s": _TIME, "observations": _array(_OBSERVATION)})),
    "/telemetry": ("alligatr.VehicleState", _obj(
        "the vehicle's state as the planner tick read it", {
            "tick_s": _TIME, "state": _STATE,
            "operator_state": {**_opt(_STATE), "description": "the state the tick's operator "
                               "commands were carried out on, read before them, when any came"},
        }, required=("tick_s", "state"))),
    "/camera": ("alligatr.CameraModel", _obj(
        "a sensor's camera model from this tick on, when it changes in flight (a real "
        "camera's frames of another size than the mission's: the model scaled to them)", {
            "time_s": _TIME, "sensor": _d(_STR, "the sensor under sensors:"),
            "model": _obj("the camera model", {
                "width_px": _INT, "height_px": _INT, "matrix": _array(_array(_NUM)),
                "distortion": _array(_NUM), "mount_rad": _array(_NUM), "name": _STR})})),
    "/tick": ("alligatr.Tick", _obj(
        "one planner tick: the signals, the proposal, the vote and the phase", {
            "time_s": _TIME, "phase": {**_STR, "description": "the phase after the tick"},
            "focus": _d(_opt(_STR), "the focus target after the tick, or null"),
            "suspended": {**_STR, "description": "why the engine did nothing, or empty"},
            "signals": {"type": "object", "additionalProperties": {
                "type": ["number", "boolean", "null"]},
                "description": "the snapshot the guards read (absent when suspended)"},
            "proposal": _opt(_TRANSITION),
            "vote": _array(_opt(_STR), "the proposals counted, oldest first (dest phases)"),
            "changes": _array(_obj("a change (in full in /transition)",
                                   {"source": _STR, "dest": _STR, "reason": _STR})),
            "setpoint": _opt(_SETPOINT),
            "faults": _array(_STR),
            "data_s": {"type": "object", "additionalProperties": _PER_KIND,
                       "description": "each target's seconds of data so far"},
            "joint_s": _d(_NUM, "seconds of joint data (every target in view) so far"),
            "collected": {"type": "object", "additionalProperties": {
                "type": "object", "additionalProperties": _array(_INT)},
                "description": "target -> kind -> indexes into this tick's /observations: "
                               "the observations this tick added to the data package"},
            "hovering": _d(_BOOL, "the operator's hover holds the mission"),
        }, required=("time_s", "phase", "focus", "suspended", "proposal", "vote", "changes",
                     "setpoint", "faults", "data_s", "joint_s", "collected", "hovering"))),
    "/transition": ("alligatr.Change", _obj("a phase change, with the guard that fired", {
        "time_s": _TIME, "source": _STR, "dest": _STR,
        "reason": {**_STR, "description": "the guard as written, or the safety rule's name"},
        "safety": _BOOL, "focus": _opt(_STR)})),
    "/setpoint": ("alligatr.Setpoint", _obj("a setpoint sent to the vehicle", {
        "time_s": _TIME, "setpoint": _SETPOINT})),
    "/vehicle/event": ("alligatr.VehicleEvent", _obj(
        "a line the vehicle reported: mode changes, refusals, the link", {
            "time_s": _TIME, "line": _d(_STR, "the event, as the run prints it")})),
    "/operator": ("alligatr.OperatorRecord", _obj(
        "an operator command and what came of it", {
            "time_s": {**_TIME, "description": "the tick it was carried out at"},
            "command": _STR, "source": _STR, "accepted": _BOOL, "outcome": _STR,
            "phase": _STR})),
    "/fault": ("alligatr.Fault", _obj("a plugin's or the recorder's fault, one line", {
        "time_s": _TIME, "line": _d(_STR, "the fault, as the run prints it")})),
    "/truth": ("alligatr.GroundTruth", _obj(
        "where the simulated ground vehicles truly were at a tick (simulated worlds only)", {
            "time_s": _TIME,
            "vehicles": {"type": "object", "additionalProperties": _array(_NUM),
                         "description": "name -> [x_m, y_m]"}})),
    "/flight/end": ("alligatr.FlightEnd", _obj("the last record: how the run ended", {
        "time_s": _TIME, "success": _BOOL, "stopped": _STR,
        "cause": _d(_STR, "the run's verdict, as its summary says it"),
        "vehicle_cause": _d(_STR, "what took the vehicle from the mission (a lost link, the "
                            "pilot), or empty"),
        "interrupted": _BOOL,
        "phases": _array(_STR, "the phases flown, in order, from the initial one"),
        "data_s": {"type": "object", "additionalProperties": _PER_KIND}})),
}


CHANNELS[DROPOUT] = (DROPOUT_SCHEMA_NAME, DROPOUT_SCHEMA)


# -- objects to records and back


def plain(obj: Any) -> dict[str, Any]:
    """A flat frozen dataclass as a record's fields (its own dict: no copy of nested values)."""
    return dict(obj.__dict__)


def to_state(state: VehicleState) -> dict[str, Any]:
    """A vehicle state as a record (its ``ages_s`` as a plain dict)."""
    out = dict(state.__dict__)
    out["ages_s"] = dict(state.ages_s)
    return out


def to_sighting(s: Sighting) -> dict[str, Any]:
    """A sighting as an item of a ``/sightings`` record (the frame itself is not in it)."""
    return {"sensor": s.sensor, "time_s": s.time_s, "pose": dict(s.pose.__dict__),
            "detections": [dict(d.__dict__) for d in s.detections]}


def to_camera(model: Any) -> dict[str, Any]:
    """A camera model as a record (``/flight/start``'s cameras, ``/camera``)."""
    return {"width_px": model.width_px, "height_px": model.height_px,
            "matrix": [list(r) for r in model.matrix], "distortion": list(model.distortion),
            "mount_rad": list(model.mount_rad), "name": model.name}


def camera_from(d: Mapping[str, Any]) -> Any:
    """A record's camera model."""
    from alligatr.perception.camera import CameraModel

    (a, b, c), (e, f, g), (h, i, j) = d["matrix"]
    (roll, pitch, yaw) = d["mount_rad"]
    return CameraModel(d["width_px"], d["height_px"], ((a, b, c), (e, f, g), (h, i, j)),
                       tuple(d["distortion"]), d.get("name", ""), (roll, pitch, yaw))


def _pairs(value: Any) -> Any:
    return None if value is None else tuple(tuple(p) for p in value)


def state_from(d: Mapping[str, Any]) -> VehicleState:
    """A ``/telemetry`` record's state."""
    fields = {k: d[k] for k in _STATE_FIELDS if k in d}
    fields["ages_s"] = dict(d.get("ages_s") or {})
    return VehicleState(**fields)


def attitude_from(d: Mapping[str, Any]) -> VehicleAttitude:
    """A record's pose."""
    return VehicleAttitude(**{k: d[k] for k in _POSE_FIELDS if k in d})


def detection_from(d: Mapping[str, Any]) -> Detection:
    """A record's detection."""
    fields = {k: d[k] for k in _DETECTION_FIELDS if k in d}
    fields["corners_px"] = _pairs(d.get("corners_px"))
    return Detection(**fields)


def sighting_from(d: Mapping[str, Any]) -> Sighting:
    """A sighting of a ``/sightings`` record."""
    return Sighting(d["sensor"], d["time_s"], attitude_from(d["pose"]),
                    [detection_from(x) for x in d["detections"]])


def observation_from(d: Mapping[str, Any]) -> Observation:
    """A record's observation."""
    fields = {k: d[k] for k in _OBSERVATION_FIELDS if k in d}
    fields["covariance_m2"] = _pairs(d["covariance_m2"])
    fields["altitude_error_m"] = tuple(d.get("altitude_error_m") or (0.0, 0.0))
    fields["attitude_bias_m"] = _pairs(d.get("attitude_bias_m")) or ()
    return Observation(**fields)


def setpoint_from(d: Mapping[str, Any]) -> Setpoint:
    """A record's setpoint."""
    return Setpoint(**{k: d[k] for k in _SETPOINT_FIELDS if k in d})


def _names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


_STATE_FIELDS = tuple(n for n in _names(VehicleState) if n != "ages_s")
_POSE_FIELDS = _names(VehicleAttitude)
_DETECTION_FIELDS = _names(Detection)
_OBSERVATION_FIELDS = _names(Observation)
_SETPOINT_FIELDS = _names(Setpoint)
