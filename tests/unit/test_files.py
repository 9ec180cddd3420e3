"""Atomic writes: a killed writer's temporary file does not stay forever."""

import os
import socket
import subprocess
import time
from pathlib import Path

import pytest

from specdenoise.files import (
    STALE_SECONDS,
    atomic_path,
    atomic_paths,
    temporary_prefix,
    temporary_suffix,
    write_text_atomic,
)


def dead_pid() -> int:
    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


def leftover(folder: Path, name: str, prefix: str, age: float = 0.0) -> Path:
    path = folder / f"{prefix}abc123{Path(name).suffix}"
    path.write_text("partial")
    if age:
        old = time.time() - age
        os.utime(path, (old, old))
    return path


def test_a_write_removes_what_a_killed_writer_left_and_nothing_else(tmp_path):
    target = tmp_path / "plot.svg"
    dead = leftover(tmp_path, "plot.svg", temporary_prefix(target, dead_pid()))
    running = leftover(tmp_path, "plot.svg", temporary_prefix(target, os.getpid()))
    elsewhere = leftover(tmp_path, "plot.svg", f".plot.svg.tmp-{socket.gethostname()}x-1-")
    elsewhere_old = leftover(tmp_path, "plot.svg", ".plot.svg.tmp-node7-1-", STALE_SECONDS + 60)
    other_file = leftover(
        tmp_path, "other.svg", temporary_prefix(tmp_path / "other.svg", dead_pid())
    )
    (tmp_path / ".hidden.svg").write_text("a user's file")
    write_text_atomic(target, "<svg/>")
    assert target.read_text() == "<svg/>"
    assert not dead.exists() and not elsewhere_old.exists()
    assert running.exists() and elsewhere.exists()  # may still be writing
    assert other_file.exists() and (tmp_path / ".hidden.svg").exists()


def test_a_failed_write_leaves_no_temporary(tmp_path):
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "out.exr") as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("writer failed")
    assert list(tmp_path.iterdir()) == []


def test_the_result_gets_the_permissions_of_a_plain_open(tmp_path):
    write_text_atomic(tmp_path / "a.txt", "x")
    (tmp_path / "b.txt").write_text("x")
    assert (tmp_path / "a.txt").stat().st_mode == (tmp_path / "b.txt").stat().st_mode


def test_outputs_written_together_appear_together_or_not_at_all(tmp_path, monkeypatch):
    """A rename that fails after another succeeded takes the first output away again, and
    the error names the output it could not place (not its deleted temporary)."""
    targets = [
        (tmp_path / "p.png", ".png"),
        (tmp_path / "t.json", ""),
        (tmp_path / "o.exr", ".exr"),
    ]
    real_replace, calls = os.replace, []

    def second_rename_fails(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device", src, None, dst)
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", second_rename_fails)
    with pytest.raises(OSError) as failed, atomic_paths(*targets) as temporaries:
        for tmp in temporaries:
            tmp.write_text("complete")
    assert failed.value.filename == str(tmp_path / "t.json")
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(os, "replace", real_replace)
    with atomic_paths(*targets) as temporaries:
        for tmp in temporaries:
            tmp.write_text("complete")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.exr", "p.png", "t.json"]


@pytest.mark.parametrize("name", ["n" * 251 + ".exr", "t." + "x" * 240, "é" * 125 + ".png"])
def test_a_name_near_the_file_systems_limit_gets_a_legal_temporary(tmp_path, name):
    """Legal names of up to 255 bytes (a long suffix, multibyte characters) are written;
    a stale temporary of the same output is still recognised and removed."""
    target = tmp_path / name
    stale = leftover(tmp_path, "x" + temporary_suffix(target), temporary_prefix(target, dead_pid()))
    write_text_atomic(target, "x")
    assert target.read_text() == "x"
    assert not stale.exists()
    assert [p.name for p in tmp_path.iterdir()] == [name]
