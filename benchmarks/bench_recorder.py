"""The flight recorder: its cost to a run, against the same run unrecorded.

    python benchmarks/bench_recorder.py [--quick] [--seed N] [--frames-s S]

1. **Recording.** The reference mission with the ``detections`` camera (two cameras at
   30 fps, the planner at 2 Hz) flown whole, in one process, with and without a
   ``Recorder`` observer (``alligatr-fsm run``'s: every sighting, tick, transition,
   setpoint and the telemetry, to an MCAP file in a temporary directory), alternating the
   two, the best of each kind: load on the machine hits both alike. The cost is the
   recorded run's extra wall time as a share of the unrecorded run's (goal: under 10%),
   then that extra time spread over the flight's planner ticks and over its camera frames,
   and split: the recorder's callbacks on the run's thread (building each record's dict),
   the close at the run's end (the writer drains its queue, writes the summary, fsyncs),
   and the rest (the writer thread's share of the interpreter while it encodes JSON, which
   holds the GIL, and the hand-over of each record); and the file's bytes per simulated
   second.
2. **Recording frames.** ``--record-frames 2Hz`` (each camera's frame as a JPEG, quality
   90, twice a second) on a ``render``-camera flight, against the same flight recorded
   without frames. Rendering and detecting 2304 x 1296 frames makes a whole flight take
   many minutes, so only its first ``--frames-s`` simulated seconds are flown (15 by
   default: the take-off and the start of the search, the field below in every frame):
   the run's loop is told to stop after the tick at that time (``fly_moments(until_us=)``,
   as a resume's catching up is). The cost is per recorded frame, and as a share of the
   flight's time.

One thread for NumPy and OpenCV, as the flight computer's run has; the writer thread is
the recorder's own. Every number is wall time on this machine, in this run.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import cv2  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

from alligatr.flightdata.recorder import Recorder  # noqa: E402
from alligatr.run import Run, RunOptions  # noqa: E402
from alligatr.validation import load  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MISSION = load(ROOT / "missions" / "alligatr.yaml")
US = 1_000_000
HOOKS = ("on_frame", "on_sightings", "on_observations", "on_tick", "on_change",
         "on_setpoint", "on_vehicle_event", "on_operator", "on_fault")


class TimedRecorder(Recorder):
    """A Recorder that adds up the wall time the run's thread spends in its callbacks."""

    spent_s = 0.0
    frame_s = 0.0  # of which in on_frame (the JPEG encoding of a recorded frame)
    frames = 0  # camera frames the run took (on_frame is told of each)
    close_s = 0.0  # in on_end: the wait for the writer to drain the queue and close the file

    def on_end(self, result: Any, run: Any) -> None:
        start = time.perf_counter()
        super().on_end(result, run)
        self.close_s += time.perf_counter() - start


def _timed(name: str) -> Any:
    hook = getattr(Recorder, name)

    def timed(self: TimedRecorder, *args: Any) -> None:
        start = time.perf_counter()
        hook(self, *args)
        spent = time.perf_counter() - start
        self.spent_s += spent
        if name == "on_frame":
            self.frame_s += spent
            self.frames += 1

    return timed


for _name in HOOKS:
    setattr(TimedRecorder, _name, _timed(_name))


def counts(path: Path) -> tuple[dict[str, int], float]:
    """A closed flight file's records per channel (its summary's), and its last time, s."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert summary.statistics is not None
    stats = summary.statistics
    topics = {i: c.topic for i, c in summary.channels.items()}
    return ({topics[i]: n for i, n in stats.channel_message_counts.items()},
            stats.message_end_time / 1e9)


class FirstSeconds(Run):
    """A run whose loop stops after the tick at ``seconds`` into the flight."""

    seconds = math.inf

    def fly_moments(self, first_us: int, *, until_us: int | None = None,
                    skip_first: bool = False) -> None:
        stop_us = first_us + round(self.seconds * US)
        super().fly_moments(first_us, skip_first=skip_first,
                            until_us=stop_us if until_us is None else min(until_us, stop_us))


def fly(seed: int, recorder: TimedRecorder | None, camera: str = "detections",
        seconds: float = math.inf) -> tuple[float, Any]:
    """Wall seconds of one run (``Run.run``, the recorder's closing included), and its result."""
    run_class = Run if math.isinf(seconds) else type("Short", (FirstSeconds,),
                                                     {"seconds": seconds})
    run = run_class(MISSION, RunOptions(seed=seed, camera=camera),
                    observers=[] if recorder is None else [recorder])
    start = time.perf_counter()
    result = run.run()
    return time.perf_counter() - start, result


def recording(seed: int, rounds: int, folder: Path) -> None:
    base_s = rec_s = math.inf
    last: TimedRecorder | None = None
    result: Any = None
    for i in range(rounds):
        wall, result = fly(seed, None)
        base_s = min(base_s, wall)
        recorder = TimedRecorder(folder / f"flight-{i}.mcap")
        wall, _ = fly(seed, recorder)
        if wall < rec_s:
            rec_s, last = wall, recorder
    assert last is not None
    assert last.stats is not None
    ticks, frames = counts(last.path)[0]["/tick"], last.frames
    extra = rec_s - base_s
    size, simulated = last.stats.bytes, result.duration_s
    print(f"recording: the reference mission, seed {seed}, detections camera; {simulated:.1f} s "
          f"simulated, {ticks} ticks, {frames} camera frames; best of {rounds} alternating "
          "rounds each")
    print(f"  unrecorded run                  {base_s:8.3f} s")
    print(f"  recorded run                    {rec_s:8.3f} s   ({last.stats.written} records, "
          f"{last.stats.dropped} dropped, {last.stats.syncs} syncs)")
    print(f"  recorder's cost                 {extra / base_s:8.1%} of the run (goal < 10%)")
    print(f"    per tick                      {extra / ticks * 1e6:8.0f} us")
    print(f"    per camera frame              {extra / frames * 1e6:8.1f} us")
    rest = extra - last.spent_s - last.close_s
    print(f"    in its callbacks              {last.spent_s / ticks * 1e6:8.0f} us per tick "
          f"({last.spent_s / extra:.0%} of the cost: building and encoding the records)")
    print(f"    closing the file              {last.close_s * 1e3:8.0f} ms "
          f"({last.close_s / extra:.0%}: the writer thread drains its queue, writes the "
          "summary, fsyncs)")
    print(f"    the rest                      {rest / ticks * 1e6:8.0f} us per tick "
          f"({rest / extra:.0%}: the writer thread's share of the interpreter as it frames "
          "and writes the chunks, and the hand-over of each record)")
    print(f"  file                            {size / simulated / 1e3:8.1f} kB per simulated s "
          f"({size / 1e6:.1f} MB, {last.stats.written / simulated:.0f} records/s)")


def frames(seed: int, rounds: int, seconds: float, folder: Path) -> None:
    plain_s = framed_s = math.inf
    framed: TimedRecorder | None = None
    plain: TimedRecorder | None = None
    for i in range(rounds):
        recorder = TimedRecorder(folder / f"plain-{i}.mcap")
        wall, _ = fly(seed, recorder, "render", seconds)
        if wall < plain_s:
            plain_s, plain = wall, recorder
        recorder = TimedRecorder(folder / f"frames-{i}.mcap", frames_hz=2.0)
        wall, _ = fly(seed, recorder, "render", seconds)
        if wall < framed_s:
            framed_s, framed = wall, recorder
    assert framed is not None
    assert framed.stats is not None
    assert plain is not None
    assert plain.stats is not None
    per_topic, simulated = counts(framed.path)
    recorded = per_topic["/frame"]
    extra = framed_s - plain_s
    frame_bytes = framed.stats.bytes - plain.stats.bytes
    print(f"recording frames: --record-frames 2Hz, render camera (2 x 2304 x 1296 at 30 fps), "
          f"the first {seconds:g} s of the flight ({simulated:.1f} s simulated); best of "
          f"{rounds} alternating rounds each")
    print(f"  recorded without frames         {plain_s:8.3f} s")
    print(f"  recorded with frames            {framed_s:8.3f} s   ({recorded} frames, "
          f"{framed.stats.dropped} records dropped)")
    print(f"  frames' cost                    {extra / plain_s:8.1%} of the flight")
    print(f"    per recorded frame            {extra / recorded * 1e3:8.1f} ms "
          f"(JPEG encoding on the run's thread: "
          f"{framed.frame_s / recorded * 1e3:.1f} ms)")
    print(f"  file                            {frame_bytes / recorded / 1e3:8.0f} kB per "
          f"frame, {frame_bytes / simulated / 1e6:.2f} MB per simulated s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds")
    parser.add_argument("--seed", type=int, default=0, help="the flights' seed")
    parser.add_argument("--frames-s", type=float, default=15.0, metavar="S",
                        help="simulated seconds of the render flight (default 15)")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        recording(args.seed, 2 if args.quick else 5, Path(tmp))
        frames(args.seed, 1 if args.quick else 3, args.frames_s, Path(tmp))


if __name__ == "__main__":
    main()
