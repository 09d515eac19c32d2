"""Camera sources for real flights: OpenCV captures read in worker threads, newest frame only.

A :class:`CaptureSource` reads one ``cv2.VideoCapture`` (a camera by index or ``/dev/videoN``,
a video file, a network stream or a GStreamer pipeline) in a daemon thread, and a
:class:`DetectionWorker` runs a sensor's detectors on its frames in another, so neither a
camera's blocking reads nor a slow detector ever stalls the planner's tick. The two are one
module of some 500 lines because they are the two halves of one policy, the latest-frame
policy below, and a worker only ever reads a source.

The latest-frame policy: a source keeps only the newest frame, never a queue. A consumer that
falls behind (a detector that takes 200 ms on a 30 fps camera) gets the frame captured just
now and skips the ones in between, which are counted (``dropped``, ``skipped``) rather than
kept. A queue would hand the detector frames that grow older the longer it runs behind, and the
localizer would place targets where they were seconds ago. What the localizer needs is a
recent frame, its capture time and the drone's pose at that time; so each frame is stamped
with the run's clock the moment ``grab()`` returns, before ``retrieve()`` spends time decoding
it, and the stamp travels with the frame and every detection made on it. Grabbing
continuously also keeps the driver's own buffer (V4L2 holds four frames) drained, so the
newest frame really is the newest.

A video file plays like a camera: paced at its own frame rate (unless ``realtime=False``, which
reads it as fast as it decodes) and, at its end, the source reports ``ended`` instead of
spinning. Live sources are paced by the camera.

Failures to open raise :class:`CaptureError` with one line saying what could not be opened and
how to fix it. A failure after that (a camera unplugged mid-flight) never raises in the
thread: the source sets ``error`` and ends.
"""

from __future__ import annotations

import math
import os
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Literal, cast

import cv2

from alligatr.api import Detection, Frame
from alligatr.budgets import Fault
from alligatr.errors import FAULT_TEXT_LIMIT, CaptureError, describe_exception, plugins_fault

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

__all__ = ["CaptureError", "CaptureSource", "DetectionResult", "DetectionWorker",
           "has_gstreamer"]

#: What a spec names: a camera device, a video file, a network stream or a GStreamer pipeline.
SourceKind = Literal["device", "file", "stream", "pipeline"]

#: The frame rate a video file is paced at when it does not say its own.
DEFAULT_FPS = 30.0

#: How long ``close`` waits for a worker thread to finish, seconds.
JOIN_TIMEOUT_S = 2.0

_LIST_DEVICES = "`v4l2-ctl --list-devices` lists them"


def has_gstreamer() -> bool:
    """True when this OpenCV was built with GStreamer (the pip wheels are not)."""
    found = re.search(r"^\s*GStreamer:\s*(\S+)", cv2.getBuildInformation(), re.MULTILINE)
    return found is not None and found.group(1).upper().startswith("YES")


def _kind(spec: str) -> SourceKind:
    if "!" in spec:
        return "pipeline"
    if spec.isdigit() or spec.startswith("/dev/"):
        return "device"
    if "://" in spec:
        return "stream"
    return "file"


def _device_index(spec: str) -> int | None:
    """The V4L2 index of ``"2"``, ``/dev/video2`` or a link to it, or None."""
    if spec.isdigit():
        return int(spec)
    found = re.fullmatch(r"/dev/video(\d+)", os.path.realpath(spec))
    return int(found.group(1)) if found else None


class CaptureSource:
    """One camera (or video file, stream, pipeline), read in a thread, newest frame only.

    The constructor only parses ``spec``; :meth:`start` opens the capture and starts the
    thread (``with CaptureSource(...) as source:`` does both and closes it at the end).

    Args:
        spec: As a user types it: a device index (``"0"``), a device path (``/dev/video0``,
            ``/dev/v4l/by-id/...``), a video file, a stream URL (``rtsp://...``) or a
            GStreamer pipeline (any text with ``!``, ending in ``appsink``).
        sensor: The sensor's name under ``sensors:``, carried by every frame.
        clock: The run's clock, seconds; it stamps each frame when ``grab()`` returns. Pacing
            a file uses the wall clock whatever this is.
        realtime: Pace a video file at its frame rate (``CAP_PROP_FPS``, 30 when unknown);
            False reads it as fast as it decodes. Default: True for files. Live sources are
            paced by the camera, and this is False for them.
        size: ``(width, height)`` in pixels to ask a camera device for; the device may pick
            another. Files, streams and pipelines (which set it in their caps) ignore it.

    Attributes:
        spec: The spec, stripped.
        kind: What it names: ``device``, ``file``, ``stream`` or ``pipeline``.
        fps: The frame rate a file is paced at, or None when it is not paced.

    Raises:
        ValueError: An empty spec, or a size that is not two positive integers.
    """

    def __init__(self, spec: str, *, sensor: str, clock: Callable[[], float] = time.monotonic,
                 realtime: bool | None = None, size: tuple[int, int] | None = None) -> None:
        self.spec = str(spec).strip()
        if not self.spec:
            raise ValueError("empty camera spec: give a device index, /dev/videoN, a video "
                             "file or a GStreamer pipeline")
        if size is not None and (len(size) != 2 or not all(
                isinstance(s, int) and s > 0 for s in size)):
            raise ValueError(f"size={size!r} must be (width, height) in whole pixels")
        self.sensor = sensor
        self.clock = clock
        self.kind: SourceKind = _kind(self.spec)
        self.realtime = self.kind == "file" and (realtime is None or bool(realtime))
        self.size = size
        self.fps: float | None = None
        self._cap: cv2.VideoCapture | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._latest: tuple[int, Frame] | None = None
        self._taken = False
        self._frames = 0
        self._dropped = 0
        self._ended = False
        self._closed = False
        self._error = ""

    def __repr__(self) -> str:
        return f"CaptureSource({self.spec!r}, sensor={self.sensor!r})"

    # -- lifecycle

    def start(self) -> None:
        """Open the capture and start reading it; does nothing if already started.

        Raises:
            CaptureError: It could not be opened; the message says what to check.
            RuntimeError: The source was closed.
        """
        if self._closed:
            raise RuntimeError(f"{self!r} is closed")
        if self._thread is not None:
            return
        cap = self._open()
        if self.kind == "device" and self.size is not None:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, float(self.size[0]))
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, float(self.size[1]))
        if self.realtime:
            fps = cap.get(cv2.CAP_PROP_FPS)
            self.fps = fps if math.isfinite(fps) and 0.0 < fps <= 1000.0 else DEFAULT_FPS
        self._cap = cap
        self._thread = threading.Thread(target=self._run, args=(cap,),
                                        name=f"capture-{self.sensor}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the thread (waiting up to ``JOIN_TIMEOUT_S``) and release the capture.

        Idempotent. Waiters in :meth:`wait` return at once.
        """
        with self._cond:
            if self._closed:
                return
            self._closed = True
            self._ended = True
            self._cond.notify_all()
        self._stop.set()
        if self._thread is not None:
            # The thread owns the capture once started and releases it on its way out:
            # releasing it here while a grab() blocks in the driver could crash OpenCV.
            self._thread.join(JOIN_TIMEOUT_S)
        elif self._cap is not None:
            self._cap.release()

    def __enter__(self) -> CaptureSource:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- frames

    def latest(self, after_seq: int = -1) -> tuple[int, Frame] | None:
        """The newest frame and its sequence number, if newer than ``after_seq``; else None.

        Never blocks beyond a lock. A frame returned here is no longer counted as dropped when
        a newer one replaces it.
        """
        with self._cond:
            return self._take(after_seq)

    def wait(self, after_seq: int, timeout_s: float) -> tuple[int, Frame] | None:
        """:meth:`latest`, waiting up to ``timeout_s`` for a frame newer than ``after_seq``.

        Returns None at the timeout, or at once when the source has ended (or is closed) and
        has nothing newer.
        """
        with self._cond:
            self._cond.wait_for(
                lambda: self._ended or (self._latest is not None
                                        and self._latest[0] > after_seq), timeout_s)
            return self._take(after_seq)

    def _take(self, after_seq: int) -> tuple[int, Frame] | None:
        item = self._latest
        if item is None or item[0] <= after_seq:
            return None
        self._taken = True
        return item

    @property
    def frames(self) -> int:
        """How many frames were captured."""
        with self._cond:
            return self._frames

    @property
    def dropped(self) -> int:
        """How many frames were replaced by a newer one before anyone took them."""
        with self._cond:
            return self._dropped

    @property
    def ended(self) -> bool:
        """True once no more frames will come: end of file, a failure, or :meth:`close`."""
        with self._cond:
            return self._ended

    @property
    def error(self) -> str:
        """Why the source ended early, one line; "" when it did not."""
        with self._cond:
            return self._error

    # -- opening

    def _open(self) -> cv2.VideoCapture:
        spec = self.spec
        if self.kind == "pipeline":
            if not has_gstreamer():
                raise CaptureError(
                    "cannot open a GStreamer pipeline: this OpenCV was built without GStreamer "
                    "(the pip opencv wheels have none); use an OpenCV build with GStreamer, "
                    "such as the Jetson's system OpenCV")
            cap = cv2.VideoCapture(spec, cv2.CAP_GSTREAMER)
            if not cap.isOpened():
                raise CaptureError(f"GStreamer pipeline did not start: {spec} (run it with "
                                   "`gst-launch-1.0` to see which element fails; it must end "
                                   "in appsink)")
            return cap
        if self.kind == "device":
            return self._open_device(spec)
        if self.kind == "file" and not Path(spec).is_file():
            raise CaptureError(f"no such video file: {spec}")
        cap = cv2.VideoCapture(spec)
        if not cap.isOpened():
            if self.kind == "stream":
                raise CaptureError(f"cannot open stream {spec} (is the camera on the network "
                                   "and the URL right? try it in `ffplay`)")
            raise CaptureError(f"cannot read video file {spec} (not a video, or its codec is "
                               "missing from this OpenCV build)")
        return cap

    def _open_device(self, spec: str) -> cv2.VideoCapture:
        named = "index " + spec if spec.isdigit() else spec
        if not spec.isdigit() and not os.path.exists(spec):
            raise CaptureError(f"no camera at {named} (is it connected? {_LIST_DEVICES})")
        index = _device_index(spec)
        if index is None:
            raise CaptureError(f"{spec} is not a V4L2 camera (/dev/videoN); {_LIST_DEVICES}")
        # By index: OpenCV's V4L2 backend opens /dev/videoN by index only, not by path.
        cap = cv2.VideoCapture(index)
        if cap.isOpened():
            return cap
        if os.path.exists(f"/dev/video{index}"):
            raise CaptureError(f"camera at {named} would not open (is another program using "
                               "it, or is this user not in the 'video' group?)")
        raise CaptureError(f"no camera at {named} (is it connected? {_LIST_DEVICES})")

    # -- the thread

    def _run(self, cap: cv2.VideoCapture) -> None:
        period_s = 1.0 / self.fps if self.fps else 0.0
        due: float | None = None  # wall-clock time the next file frame is due
        seq = 0
        error = ""
        try:
            while not self._stop.is_set():
                if period_s and due is not None:
                    delay = due - time.monotonic()
                    if delay > 0.0 and self._stop.wait(delay):
                        break
                grabbed = cap.grab()
                stamp = self.clock()  # the capture time: before retrieve() decodes
                if not grabbed:
                    if self.kind != "file":
                        error = self._lost(f"read failed after {seq} frames (disconnected?)")
                    break
                ok, image = cap.retrieve()
                if not ok or image is None or getattr(image, "size", 0) == 0:
                    error = self._lost(f"frame {seq} could not be decoded")
                    break
                if period_s:
                    now = time.monotonic()
                    # Keep the file's cadence; after a stall (a slow decode) start it afresh
                    # rather than rushing through the frames that fell behind.
                    due = now + period_s if due is None or now - due > period_s \
                        else due + period_s
                frame = Frame(cast("npt.NDArray[np.uint8]", image), float(stamp), self.sensor)
                with self._cond:
                    if self._latest is not None and not self._taken:
                        self._dropped += 1
                    self._latest = (seq, frame)
                    self._taken = False
                    self._frames += 1
                    self._cond.notify_all()
                seq += 1
        except Exception as exc:  # never raise in the thread: the source just ends
            error = self._lost(f"{describe_exception(exc, FAULT_TEXT_LIMIT)} after {seq} frames")
        finally:
            cap.release()
            with self._cond:
                self._ended = True
                self._error = error
                self._cond.notify_all()

    def _lost(self, why: str) -> str:
        what = {"device": "camera", "file": "video file", "stream": "stream",
                "pipeline": "GStreamer pipeline"}[self.kind]
        named = "index " + self.spec if self.spec.isdigit() else self.spec
        return f"{what} {named}: {why}"


@dataclass(frozen=True)
class DetectionResult:
    """What the detectors found on one frame.

    Attributes:
        sensor: The sensor that took the frame.
        seq: The frame's sequence number in its source.
        time_s: The frame's capture time, on the run's clock.
        detections: What was found, in pixels.
        faults: The plugins that failed on the frame (``capture`` for the detector call itself).
        latency_s: From the capture to the end of detection, seconds.
    """

    sensor: str
    seq: int
    time_s: float
    detections: tuple[Detection, ...]
    faults: tuple[Fault, ...]
    latency_s: float


class DetectionWorker:
    """Runs a detector on a source's newest frame in a thread, so detection never stalls a tick.

    The worker takes the newest frame it has not processed, detects on it, and takes the
    newest again: frames that arrive while it is busy are skipped (``skipped``), never queued.
    Results wait in a list for :meth:`drain`. It ends after the source's last frame.

    Args:
        source: The frames; its ``clock`` times the latency.
        detect: ``SensorPipeline.detect`` or any callable of a frame returning
            ``(detections, faults)``. It runs in the worker's thread only. An exception from
            it, or a result of another shape, becomes a fault of plugin ``capture``.
        on_result: Called in the worker's thread with each result, after it is queued for
            :meth:`drain`; an exception from it is kept in ``error``.
    """

    #: How often an idle worker looks whether it was closed, seconds.
    POLL_S = 0.1

    def __init__(self, source: CaptureSource,
                 detect: Callable[[Frame], tuple[list[Detection], list[Fault]]], *,
                 on_result: Callable[[DetectionResult], object] | None = None) -> None:
        self.source = source
        self.detect = detect
        self.on_result = on_result
        self._lock = threading.Lock()
        self._results: list[DetectionResult] = []
        self._processed = 0
        self._skipped = 0
        self._error = ""
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start the thread; does nothing if already started.

        Raises:
            RuntimeError: The worker was closed.
        """
        if self._stop.is_set():
            raise RuntimeError("the detection worker is closed")
        if self._thread is None:
            self._thread = threading.Thread(target=self._run,
                                            name=f"detect-{self.source.sensor}", daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Stop the thread, waiting up to ``JOIN_TIMEOUT_S``; idempotent; the source stays open.

        A detector call in progress finishes first.
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join(JOIN_TIMEOUT_S)  # the thread sets _done on its way out
        else:
            self._done.set()

    def __enter__(self) -> DetectionWorker:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def drain(self) -> list[DetectionResult]:
        """The results since the last call, oldest first; never blocks beyond a lock."""
        with self._lock:
            out, self._results = self._results, []
        return out

    def join(self, timeout_s: float | None = None) -> bool:
        """Wait until the worker has ended; True if it has."""
        return self._done.wait(timeout_s)

    @property
    def processed(self) -> int:
        """How many frames the detector ran on."""
        with self._lock:
            return self._processed

    @property
    def skipped(self) -> int:
        """How many of the source's frames went by while the detector was busy."""
        with self._lock:
            return self._skipped

    @property
    def ended(self) -> bool:
        """True once the source's last frame is processed, or the worker is closed."""
        return self._done.is_set()

    @property
    def error(self) -> str:
        """The last failure of ``on_result``, one line; "" when there was none."""
        with self._lock:
            return self._error

    def _run(self) -> None:
        last = -1
        try:
            while not self._stop.is_set():
                item = self.source.wait(last, self.POLL_S)
                if item is None:
                    if self.source.ended and self.source.latest(last) is None:
                        break
                    continue
                seq, frame = item
                result = self._detect(seq, frame)
                with self._lock:
                    self._skipped += seq - last - 1
                    self._processed += 1
                    self._results.append(result)
                last = seq
                if self.on_result is not None:
                    try:
                        self.on_result(result)
                    except BaseException as exc:
                        if not plugins_fault(exc):
                            raise
                        with self._lock:
                            self._error = "on_result: " + describe_exception(
                                exc, FAULT_TEXT_LIMIT)
        finally:
            self._done.set()

    def _detect(self, seq: int, frame: Frame) -> DetectionResult:
        try:
            detections, faults = self.detect(frame)
            found, failed = tuple(detections), tuple(faults)
        except BaseException as exc:  # a plugin's sys.exit too
            if not plugins_fault(exc):
                raise
            found, failed = (), (Fault("capture", "detect",
                                       describe_exception(exc, FAULT_TEXT_LIMIT),
                                       frame.time_s),)
        latency_s = float(self.source.clock()) - frame.time_s
        return DetectionResult(frame.sensor, seq, frame.time_s, found, failed, latency_s)
