"""alligatr.files.write_file: an output never destroys what is at its path (issue 13, item 5)."""

from __future__ import annotations

import os
import stat
import threading
from pathlib import Path

import pytest

from alligatr import cli
from alligatr.files import OutputError, write_file

ROOT = Path(__file__).resolve().parents[2]


def test_a_new_file_gets_the_usual_mode(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        write_file(tmp_path / "d.svg", b"new")
    finally:
        os.umask(umask)
    assert (tmp_path / "d.svg").read_bytes() == b"new"
    assert stat.S_IMODE((tmp_path / "d.svg").stat().st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.svg"]


def test_an_existing_file_keeps_its_mode_and_its_hard_links(tmp_path: Path) -> None:
    kept = tmp_path / "kept.svg"
    kept.write_bytes(b"old")
    kept.chmod(0o640)
    write_file(kept, b"new")
    assert kept.read_bytes() == b"new"
    assert stat.S_IMODE(kept.stat().st_mode) == 0o640
    linked = tmp_path / "linked.svg"
    linked.write_bytes(b"old")
    os.link(linked, tmp_path / "other-name.svg")
    write_file(linked, b"new")
    assert (tmp_path / "other-name.svg").read_bytes() == b"new"  # still one file
    assert linked.stat().st_nlink == 2


def test_a_symbolic_link_is_written_through_and_stays_a_link(tmp_path: Path) -> None:
    real = tmp_path / "real.svg"
    real.write_bytes(b"old")
    link = tmp_path / "link.svg"
    link.symlink_to(real)
    write_file(link, b"new")
    assert link.is_symlink()
    assert real.read_bytes() == b"new"


def test_a_fifo_and_a_device_are_written_as_they_are(tmp_path: Path) -> None:
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    write_file(fifo, b"through the pipe")
    reader.join(10.0)
    assert got == [b"through the pipe"]
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    if Path("/dev/null").exists():
        null = tmp_path / "null.svg"
        null.symlink_to("/dev/null")
        write_file(null, b"nothing")
        assert stat.S_ISCHR(Path("/dev/null").stat().st_mode)  # never replaced by a file


def test_a_directory_or_the_input_is_refused_and_nothing_is_left_behind(tmp_path: Path) -> None:
    (tmp_path / "d.svg").mkdir()
    with pytest.raises(OutputError, match="it is a directory"):
        write_file(tmp_path / "d.svg", b"x")
    mission = tmp_path / "m.yaml"
    mission.write_text("mission text", encoding="utf-8")
    with pytest.raises(OutputError, match="the input: not overwriting it"):
        write_file(tmp_path / "." / "m.yaml", b"digraph {}", inputs=[mission])
    assert mission.read_text(encoding="utf-8") == "mission text"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.svg", "m.yaml"]


def test_a_failed_write_leaves_neither_half_a_file_nor_its_temporary(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "d.svg"
    target.write_bytes(b"old")

    def refuse(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OutputError, match="No space left on device"):
        write_file(target, b"new")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.svg"]


def test_graph_refuses_to_draw_over_its_own_mission(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m.yaml"
    text = (ROOT / "missions" / "alligatr.yaml").read_text(encoding="utf-8")
    mission.write_text(text, encoding="utf-8")
    code = cli.main(["graph", str(mission), "--format", "dot", "-o", str(mission)])
    err = capsys.readouterr().err
    assert code == 1
    assert "the input: not overwriting it" in err
    assert mission.read_text(encoding="utf-8") == text
