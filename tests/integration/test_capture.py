"""Camera sources on real video files: pacing, the latest-frame policy, detection threads."""

from __future__ import annotations

import itertools
import statistics
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from alligatr.budgets import Fault
from alligatr.perception import capture
from alligatr.perception.capture import CaptureError, CaptureSource, DetectionWorker, has_gstreamer
from alligatr.perception.detectors.aruco import ArucoDetector
from alligatr.perception.pipeline import SensorPipeline

FPS = 30.0
BAR_FRAMES = 60
BAR_W_PX = 8  # frame k has a white bar over columns 8k to 8k + 7
MARKER_FRAMES = 30
MARKER_PX = 80
FIXED_ID, MOVING_ID = 7, 3
FIXED_AT = (420, 300)  # the fixed marker's top-left pixel


def _write_video(path: Path, images: list[np.ndarray]) -> Path:
    height, width = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (width, height))
    assert writer.isOpened(), "this OpenCV cannot write MJPG AVI files"
    for image in images:
        writer.write(image)
    writer.release()
    return path


def _bar_image(k: int) -> np.ndarray:
    image = np.zeros((48, BAR_W_PX * BAR_FRAMES, 3), np.uint8)
    image[:, BAR_W_PX * k:BAR_W_PX * (k + 1)] = 255
    return image


def _bar_number(image: np.ndarray) -> int:
    """The frame number a bar frame encodes (the bar's centre column)."""
    lit = np.flatnonzero(image.mean(axis=(0, 2)) > 128)
    return round((lit.mean() - (BAR_W_PX - 1) / 2) / BAR_W_PX)


def _moving_at(k: int) -> tuple[int, int]:
    return 40 + 8 * k, 60 + 3 * k


def _marker_image(k: int) -> np.ndarray:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    image = np.full((480, 640, 3), 255, np.uint8)
    for marker, (x, y) in ((MOVING_ID, _moving_at(k)), (FIXED_ID, FIXED_AT)):
        square = cv2.aruco.generateImageMarker(dictionary, marker, MARKER_PX)
        image[y:y + MARKER_PX, x:x + MARKER_PX] = square[:, :, None]
    return image


@pytest.fixture(scope="module")
def bars(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "bars.avi"
    return _write_video(path, [_bar_image(k) for k in range(BAR_FRAMES)])


@pytest.fixture(scope="module")
def markers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "markers.avi"
    return _write_video(path, [_marker_image(k) for k in range(MARKER_FRAMES)])


def _wait_until_ended(source: CaptureSource, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not source.ended and time.monotonic() < deadline:
        source.wait(source.frames - 1, 0.1)
    assert source.ended


class _Recorded:
    """A real ``VideoCapture`` whose calls are logged (and whose grab can fail after a while)."""

    def __init__(self, real: type[cv2.VideoCapture], target: str, log: list[str],
                 fail_after: int | None = None) -> None:
        self._cap = real(target)
        self._log = log
        self._fail_after = fail_after
        self._grabs = 0

    def isOpened(self) -> bool:
        return self._cap.isOpened()

    def get(self, prop: int) -> float:
        return self._cap.get(prop)

    def set(self, prop: int, value: float) -> bool:
        return self._cap.set(prop, value)

    def grab(self) -> bool:
        self._log.append("grab")
        self._grabs += 1
        if self._fail_after is not None and self._grabs > self._fail_after:
            return False
        return self._cap.grab()

    def retrieve(self) -> tuple[bool, np.ndarray]:
        self._log.append("retrieve")
        return self._cap.retrieve()

    def release(self) -> None:
        self._log.append("release")
        self._cap.release()


# -- the source


def test_a_video_file_plays_in_order_at_its_own_frame_rate_then_ends(bars):
    taken = []
    with CaptureSource(str(bars), sensor="primary") as source:
        assert source.realtime
        assert source.fps == pytest.approx(FPS)
        last = -1
        while (item := source.wait(last, 1.0)) is not None:
            last = item[0]
            taken.append(item)
        assert source.ended
        assert source.error == ""
        assert source.frames == BAR_FRAMES
        assert source.dropped == 0

    assert [seq for seq, _ in taken] == list(range(BAR_FRAMES))
    assert [_bar_number(frame.image) for _, frame in taken] == list(range(BAR_FRAMES))
    times = [frame.time_s for _, frame in taken]
    assert all(b > a for a, b in itertools.pairwise(times))
    # 59 frame periods at 30 fps: 1.97 s; an unpaced read takes a few milliseconds.
    assert 1.5 <= times[-1] - times[0] < 4.0
    assert {frame.sensor for _, frame in taken} == {"primary"}
    assert taken[0][1].image.shape == (48, BAR_W_PX * BAR_FRAMES, 3)


def test_a_slow_reader_gets_only_the_newest_frame_and_the_skipped_ones_count_as_dropped(bars):
    taken = []
    with CaptureSource(str(bars), sensor="primary") as source:
        first = source.wait(-1, 1.0)
        assert first is not None
        taken.append(first)
        last = first[0]
        while not source.ended:
            time.sleep(0.2)
            captured = source.frames
            item = source.latest(last)
            if item is not None:
                assert item[0] >= captured - 1  # the newest, not the oldest waiting
                last = item[0]
                taken.append(item)
        if (item := source.latest(last)) is not None:
            taken.append(item)
        assert source.latest(taken[-1][0]) is None
        assert source.latest() is taken[-1]  # the newest stays readable
        dropped = source.dropped

    seqs = [seq for seq, _ in taken]
    assert seqs[-1] == BAR_FRAMES - 1
    assert all(b > a for a, b in itertools.pairwise(seqs))
    assert max(b - a for a, b in itertools.pairwise(seqs)) >= 4  # 0.2 s is six frames
    assert [_bar_number(frame.image) for _, frame in taken] == seqs
    # Every frame was either taken once or overwritten untaken.
    assert dropped == BAR_FRAMES - len(taken) > 0


def test_a_file_read_with_realtime_false_goes_as_fast_as_it_decodes(bars):
    start = time.monotonic()
    with CaptureSource(str(bars), sensor="primary", realtime=False) as source:
        _wait_until_ended(source)
        elapsed = time.monotonic() - start
        assert not source.realtime
        assert source.fps is None
        assert source.frames == BAR_FRAMES
        assert source.error == ""
        newest = source.latest()
    assert elapsed < 1.0  # paced, it would take 1.97 s
    assert newest is not None
    assert newest[0] == BAR_FRAMES - 1
    assert _bar_number(newest[1].image) == BAR_FRAMES - 1


def test_each_frame_is_stamped_by_the_clock_after_grab_and_before_retrieve(bars, monkeypatch):
    log: list[str] = []
    real = cv2.VideoCapture
    monkeypatch.setattr(capture.cv2, "VideoCapture", lambda target: _Recorded(real, target, log))
    ticks = itertools.count()

    def clock() -> float:
        log.append("clock")
        return 0.5 * next(ticks)

    seen = []
    with CaptureSource(str(bars), sensor="primary", clock=clock, realtime=False) as source:
        while (item := source.wait(seen[-1][0] if seen else -1, 1.0)) is not None:
            seen.append(item)
        _wait_until_ended(source)

    assert log[:3 * BAR_FRAMES] == ["grab", "clock", "retrieve"] * BAR_FRAMES
    assert log[3 * BAR_FRAMES:] == ["grab", "clock", "release"]  # the end of the file
    assert seen[-1][0] == BAR_FRAMES - 1
    assert all(frame.time_s == 0.5 * seq for seq, frame in seen)


def test_a_camera_that_stops_mid_stream_sets_error_and_ends_without_raising(bars, monkeypatch):
    real = cv2.VideoCapture
    opened = []

    def camera(target: int) -> _Recorded:
        opened.append(target)
        return _Recorded(real, str(bars), [], fail_after=10)

    monkeypatch.setattr(capture.cv2, "VideoCapture", camera)
    with CaptureSource("0", sensor="primary", realtime=True) as source:
        assert not source.realtime  # a camera paces itself
        _wait_until_ended(source)
        assert opened == [0]
        assert source.frames == 10
        assert "index 0" in source.error
        assert "read failed" in source.error
        assert "\n" not in source.error
        assert source.latest() is not None  # the last good frame stays readable


def test_close_stops_a_playing_file_at_once_and_is_idempotent(bars):
    source = CaptureSource(str(bars), sensor="close-test")
    source.start()
    assert source.wait(-1, 1.0) is not None
    start = time.monotonic()
    source.close()
    assert time.monotonic() - start < 0.5
    assert source.ended
    assert source.frames < BAR_FRAMES
    assert "capture-close-test" not in {t.name for t in threading.enumerate()}
    source.close()
    assert source.wait(10**6, 5.0) is None  # at once: nothing more will come
    with pytest.raises(RuntimeError, match="closed"):
        source.start()


# -- opening failures


def test_a_missing_video_file_names_the_path(tmp_path):
    missing = tmp_path / "flight.mp4"
    source = CaptureSource(str(missing), sensor="primary")  # the constructor opens nothing
    with pytest.raises(CaptureError) as err:
        source.start()
    assert str(err.value) == f"no such video file: {missing}"
    source.close()


def test_a_file_that_is_not_a_video_says_so(tmp_path):
    text = tmp_path / "notes.avi"
    text.write_text("not a video")
    with pytest.raises(CaptureError, match=r"^cannot read video file .*notes\.avi \(not a video"):
        CaptureSource(str(text), sensor="primary").start()


@pytest.mark.parametrize(("spec", "named"), [("99", "index 99"), ("/dev/video99", "/dev/video99")])
def test_a_missing_camera_names_its_index_or_path_and_how_to_list_them(spec, named):
    with pytest.raises(CaptureError) as err:
        CaptureSource(spec, sensor="primary").start()
    message = str(err.value)
    assert message.startswith(f"no camera at {named} (is it connected?")
    assert "v4l2-ctl --list-devices" in message
    assert "\n" not in message


def test_a_pipeline_without_gstreamer_in_opencv_says_it_is_not_built_in():
    if has_gstreamer():
        pytest.skip("this OpenCV has GStreamer")
    source = CaptureSource("videotestsrc ! videoconvert ! appsink", sensor="primary")
    assert source.kind == "pipeline"
    with pytest.raises(CaptureError) as err:
        source.start()
    message = str(err.value)
    assert "built without GStreamer" in message
    assert "OpenCV build with GStreamer" in message
    assert "\n" not in message


def test_has_gstreamer_reads_opencvs_build_information():
    info = cv2.getBuildInformation()
    [line] = [line for line in info.splitlines() if line.strip().startswith("GStreamer:")]
    assert has_gstreamer() == ("YES" in line)


def test_an_empty_spec_or_a_bad_size_is_refused():
    with pytest.raises(ValueError, match="empty camera spec"):
        CaptureSource("  ", sensor="primary")
    with pytest.raises(ValueError, match=r"must be \(width, height\)"):
        CaptureSource("0", sensor="primary", size=(1280, 0))


# -- the detection worker


def test_the_aruco_detector_finds_the_drawn_markers_with_their_capture_times(markers):
    pipeline = SensorPipeline("primary", None,
                              [("aruco", ArucoDetector({"min_marker_px": 20}))], [])
    with CaptureSource(str(markers), sensor="primary") as source, \
            DetectionWorker(source, pipeline.detect) as worker:
        assert worker.join(5.0)
        results = worker.drain()
        assert worker.drain() == []
        assert worker.processed == len(results)
        assert worker.processed + worker.skipped == MARKER_FRAMES
        start_s = source.clock()

    assert len(results) >= MARKER_FRAMES // 2  # aruco takes milliseconds a frame
    assert results[-1].seq == MARKER_FRAMES - 1
    assert all(b.seq > a.seq and b.time_s > a.time_s for a, b in itertools.pairwise(results))
    for r in results:
        assert r.sensor == "primary"
        assert r.faults == ()
        assert 0.0 <= r.latency_s < 0.2
        assert r.time_s < start_s
        by_id = {d.marker_id: d for d in r.detections}
        assert sorted(by_id) == [MOVING_ID, FIXED_ID]
        for marker, (x, y) in ((MOVING_ID, _moving_at(r.seq)), (FIXED_ID, FIXED_AT)):
            d = by_id[marker]
            assert d.u_px == pytest.approx(x + MARKER_PX / 2, abs=1.5)
            assert d.v_px == pytest.approx(y + MARKER_PX / 2, abs=1.5)
            assert d.time_s == r.time_s
            assert d.sensor == "primary"


def test_a_slow_detector_never_stalls_drain_and_always_takes_the_newest_frame(bars):
    seen_bars = []

    def slow(frame):
        seen_bars.append(_bar_number(frame.image))
        time.sleep(0.2)
        return [], []

    results = []
    drain_s = []
    with CaptureSource(str(bars), sensor="primary") as source, \
            DetectionWorker(source, slow) as worker:
        while not worker.ended:
            start = time.monotonic()
            results.extend(worker.drain())
            drain_s.append(time.monotonic() - start)
            time.sleep(0.01)
        results.extend(worker.drain())
        skipped, processed = worker.skipped, worker.processed

    assert len(drain_s) > 50
    assert max(drain_s) < 0.05
    assert processed == len(results) < BAR_FRAMES // 3
    assert skipped > 0
    assert processed + skipped == BAR_FRAMES
    seqs = [r.seq for r in results]
    assert seen_bars == seqs
    gaps = [b - a for a, b in itertools.pairwise(seqs)]
    assert all(g >= 4 for g in gaps[:-1])  # the end of the file may come sooner
    assert statistics.median(gaps) >= 5
    for r in results:
        # 0.2 s of detection plus the frame's age when taken: under a frame period or two.
        assert 0.2 <= r.latency_s < 0.3


def test_a_detector_that_raises_becomes_a_capture_fault_and_the_worker_keeps_going(bars):
    calls = itertools.count(1)

    def flaky(frame):
        n = next(calls)
        if n == 1:
            raise ValueError("bad frame 1")
        if n == 3:
            raise SystemExit(2)
        return [], []

    with CaptureSource(str(bars), sensor="primary") as source, \
            DetectionWorker(source, flaky) as worker:
        deadline = time.monotonic() + 3.0
        while worker.processed < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not worker.ended
        results = worker.drain()

    assert len(results) >= 5
    first, _, third = results[:3]
    assert first.faults == (Fault("capture", "detect", "ValueError: bad frame 1", first.time_s),)
    assert third.faults == (Fault("capture", "detect", "SystemExit: 2", third.time_s),)
    assert [r.faults for r in results[3:]] == [()] * (len(results) - 3)
    assert results[1].faults == ()
    assert all(r.detections == () for r in results)


def test_on_result_sees_every_result_and_its_failure_is_kept_not_raised(bars):
    got = []

    def on_result(result):
        got.append(result.seq)
        raise RuntimeError("dashboard gone")

    with CaptureSource(str(bars), sensor="primary", realtime=False) as source, \
            DetectionWorker(source, lambda frame: ([], []), on_result=on_result) as worker:
        assert worker.join(5.0)
        results = worker.drain()
    assert got == [r.seq for r in results]
    assert got[-1] == BAR_FRAMES - 1
    assert worker.error == "on_result: RuntimeError: dashboard gone"


# --- a whole run with real frames: --camera capture on the simulated autopilot -------------

def _field_image(k: int) -> np.ndarray:
    """A half-resolution frame of the primary camera: rgv_a's marker (1) and rgv_b's (2)."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    image = np.full((648, 1152, 3), 90, np.uint8)
    for marker, (x, y) in ((1, (300 + 2 * k, 200)), (2, (800, 400))):
        square = cv2.aruco.generateImageMarker(dictionary, marker, 72)
        image[y - 8:y + 80, x - 8:x + 80] = 255  # the white border around it
        image[y:y + 72, x:x + 72] = square[:, :, None]
    return image


def test_a_run_on_the_autopilot_localizes_what_a_real_camera_sees(tmp_path: Path) -> None:
    from alligatr.api import RunObserver
    from alligatr.run import Callbacks, Run, RunOptions
    from alligatr.run.sources import POSE_GAP_S, CapturedFrames
    from alligatr.sim.autopilot import SimAutopilot
    from alligatr.validation import load

    video = _write_video(tmp_path / "field.avi", [_field_image(k) for k in range(90)])
    mission = load(Path(__file__).resolve().parents[2] / "missions" / "alligatr.yaml")
    faults: list[str] = []
    source: list[CaptureSource] = []

    class EndOfVideo(RunObserver):
        def on_tick(self, decision: object, run: Run) -> None:
            assert isinstance(run.source, CapturedFrames)
            if not source:
                source.append(run.source.captures["primary"])
            if source[0].ended:
                raise KeyboardInterrupt  # the video is over: end as Ctrl-C does

    with SimAutopilot("tcpin:127.0.0.1:0", ekf_ready_s=0.5) as ap:
        ap.start(speed=1.0)  # real time: the frames come at the wall clock's pace
        run = Run(mission, RunOptions(
            vehicle="mavlink", camera="capture", sources={"primary": str(video)},
            vehicle_params={"connect": f"tcp:127.0.0.1:{ap.port}"}),
            observers=[Callbacks(on_fault=faults.append), EndOfVideo()])
        result = run.run()
        start = run.start_s
    assert result.interrupted
    tracks = run.tracker.tracks
    for name in ("rgv_a", "rgv_b"):
        assert tracks[name].seen, name  # both markers found, placed and tracked
    # The frames were half the mission's resolution: the camera model was scaled to them.
    assert any(f.startswith("capture.primary: frames are 1152 x 648, not the mission's "
                            "2304 x 1296") for f in faults), faults
    # Each observation carries its frame's capture time on the autopilot's clock.
    assert tracks["rgv_a"].last_seen_s is not None
    # (A frame up to the pose gap before the first tick takes the first tick's pose: a machine
    # slow to start the run's loop sees one there.)
    assert start - POSE_GAP_S <= tracks["rgv_a"].last_seen_s <= start + result.duration_s
    assert source[0].frames == 90


def test_a_camera_that_will_not_open_stops_the_run_before_the_copter_arms(
        tmp_path: Path) -> None:
    import subprocess
    import sys

    from alligatr.sim.autopilot import SimAutopilot

    missing = tmp_path / "nothing.avi"
    with SimAutopilot("tcpin:127.0.0.1:0", ekf_ready_s=0.5) as ap:
        ap.start(speed=5.0)
        done = subprocess.run(
            [sys.executable, "-m", "alligatr.cli", "run", "missions/alligatr.yaml", "--vehicle",
             "mavlink", "--connect", f"tcp:127.0.0.1:{ap.port}", "--camera", "capture",
             "--source", f"primary={missing}"], cwd=Path(__file__).resolve().parents[2],
            stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
        armed = ap.armed
    assert done.returncode == 3, done.stdout + done.stderr
    assert done.stderr.strip() == f"alligatr-fsm run: camera: no such video file: {missing}"
    assert not armed
