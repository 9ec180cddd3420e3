"""Atomic writes: a killed writer's temporary file does not stay forever."""

import os
import socket
import subprocess
import time
from pathlib import Path

import pytest

from specdenoise.files import STALE_SECONDS, atomic_path, temporary_prefix, write_text_atomic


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
