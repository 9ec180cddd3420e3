"""Atomic file output: write to a temporary name in the target folder, then rename,
so a failed or killed step never leaves a partial file behind."""

from __future__ import annotations

import contextlib
import csv
import glob
import io
import json
import os
import re
import socket
import tempfile
import time
from pathlib import Path

# A temporary file older than this is left over from a killed run, whoever wrote it.
STALE_SECONDS = 24 * 3600


# Of an output's name in its temporary's: a longer one is cut and a hash of it added, so
# that a legal name near the file system's 255 bytes still gets a legal temporary beside it.
MAX_TAG_BYTES = 160


def temporary_tag(path: Path) -> str:
    """The output's name as its temporaries carry it (cut, and hashed, beyond MAX_TAG_BYTES)."""
    name = path.name
    encoded = os.fsencode(name)
    if len(encoded) <= MAX_TAG_BYTES:
        return name
    import hashlib  # here: it maps OpenSSL's library, ≈ 3 MB of every process's memory

    digest = hashlib.sha1(encoded).hexdigest()[:12]
    return f"{encoded[: MAX_TAG_BYTES // 2].decode('utf-8', 'ignore')}~{digest}"


def temporary_prefix(path: Path, pid: int | None = None) -> str:
    """``.NAME.tmp-HOST-PID-``: names the writer, so a later write can tell a dead one's."""
    return f".{temporary_tag(path)}.tmp-{socket.gethostname()}-{pid or os.getpid()}-"


def remove_stale_temporaries(path: Path, suffix: str) -> list[Path]:
    """Remove the temporaries of ``path`` (with the temporaries' ``suffix``) left by a
    killed writer (SIGKILL, power loss): those of a process of this host that no longer
    runs, and any older than a day."""
    pattern = re.compile(
        rf"\.{re.escape(temporary_tag(path))}\.tmp-(?P<host>.+)-(?P<pid>\d+)-[^-]+{re.escape(suffix)}"
    )
    removed = []
    for candidate in path.parent.glob(f".{glob.escape(temporary_tag(path))}.tmp-*"):
        match = pattern.fullmatch(candidate.name)
        if not match:
            continue
        try:
            age = time.time() - candidate.stat().st_mtime
        except FileNotFoundError:
            continue
        mine = match["host"] == socket.gethostname()
        if age > STALE_SECONDS or (mine and not process_alive(int(match["pid"]))):
            candidate.unlink(missing_ok=True)
            removed.append(candidate)
    return removed


def process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


# A writer's extension kept on its temporary (OpenEXR, matplotlib choose by it); a longer
# "suffix" is part of a name, whose temporary then has none (or the name would overflow).
MAX_SUFFIX_BYTES = 16


def temporary_suffix(path: Path, suffix: str = "") -> str:
    suffix = suffix or path.suffix
    return suffix if len(os.fsencode(suffix)) <= MAX_SUFFIX_BYTES else ""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``,
    on any exception it is removed. ``suffix`` keeps an extension a writer may need.
    Temporaries a killed writer left for ``path`` are removed first."""
    with atomic_paths((path, suffix)) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_paths(*targets: tuple[str | os.PathLike, str]):
    """Temporaries for outputs (``(path, suffix)`` pairs) that appear together or not at
    all: renamed into place, in the order given, when the block succeeds; on any
    exception every temporary is removed, and a failed rename also removes the outputs
    renamed before it. An OSError of a temporary's creation or rename names its target."""
    temporaries = []
    try:
        for path, suffix in targets:
            path = Path(path)
            suffix = temporary_suffix(path, suffix)
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                remove_stale_temporaries(path, suffix)
                fd, tmp = tempfile.mkstemp(
                    prefix=temporary_prefix(path), suffix=suffix, dir=path.parent
                )
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror, str(path)) from None
            os.close(fd)
            temporaries.append((path, Path(tmp)))
        yield [tmp for _, tmp in temporaries]
        # mkstemp creates 0600; give the results the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        placed = []
        try:
            for path, tmp in temporaries:
                try:
                    os.chmod(tmp, 0o666 & ~umask)
                    os.replace(tmp, path)
                except OSError as exc:
                    raise OSError(exc.errno, exc.strerror, str(path)) from None
                placed.append(path)
        except BaseException:
            for path in placed:
                path.unlink(missing_ok=True)
            raise
    finally:
        for _, tmp in temporaries:
            tmp.unlink(missing_ok=True)


def write_error_reason(exc: Exception) -> str:
    """One line: the OS's words for an OSError (read-only, full, a directory …)."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


@contextlib.contextmanager
def writing(path: str | os.PathLike):
    """An OSError inside is one line naming ``path`` (a SpecdenoiseError)."""
    from specdenoise.errors import SpecdenoiseError

    try:
        yield
    except OSError as exc:
        raise SpecdenoiseError(f"{path}: cannot write ({write_error_reason(exc)})") from None


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    with writing(path), atomic_path(path) as tmp:
        tmp.write_text(text)


def json_text(data) -> str:
    """The JSON files' text: sorted keys, indented, a final newline."""
    return json.dumps(data, indent=2, sort_keys=True) + "\n"


def write_json_atomic(path: str | os.PathLike, data) -> None:
    write_text_atomic(path, json_text(data))


def csv_text(rows, columns) -> str:
    """Rows (dicts) as CSV text with the given column order; missing keys stay empty."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def write_csv_atomic(path: str | os.PathLike, rows, columns) -> None:
    write_text_atomic(path, csv_text(rows, columns))


# The longest name of one path component on the usual file systems (ext4, xfs, tmpfs).
NAME_MAX = 255


def check_path_name(option: str, path: str | os.PathLike) -> None:
    """Refuse a path no file can have here, or that the OpenEXR library cannot open: a
    component longer than NAME_MAX bytes, or bytes that are not UTF-8 (the library takes
    names as UTF-8 text)."""
    from specdenoise.errors import SpecdenoiseError

    shown = os.fsdecode(path)
    try:
        os.fsencode(path).decode("utf-8")
    except UnicodeDecodeError:
        raise SpecdenoiseError(
            f"{option} {shown!r}: the name is not valid UTF-8 (specdenoise takes names as "
            "UTF-8 text, as the OpenEXR library does; rename the file)"
        ) from None
    long = next((c for c in Path(path).parts if len(os.fsencode(c)) > NAME_MAX), None)
    if long is not None:
        raise SpecdenoiseError(
            f"{option} {shown[:80]}…: a name in it is {len(os.fsencode(long))} bytes long, "
            f"more than a file system allows ({NAME_MAX})"
        )


def check_output_paths(outputs: dict[str, str | None], inputs: dict[str, str | None]) -> None:
    """Refuse outputs that would destroy an input, collide, or cannot be files.

    ``outputs`` and ``inputs`` map option names (``--out``) to paths (None: not given).
    """
    from specdenoise.errors import SpecdenoiseError

    given_inputs = {opt: Path(p) for opt, p in inputs.items() if p}
    for option, path in given_inputs.items():
        check_path_name(option, path)
    seen: dict[Path, str] = {}
    for option, value in outputs.items():
        if value is None:
            continue
        if not str(value).strip():
            raise SpecdenoiseError(f"{option}: empty path")
        path = Path(value)
        check_path_name(option, value)
        if os.path.basename(str(value)) in ("", ".", "..") or path.is_dir():
            raise SpecdenoiseError(f"{option} {value}: is a directory, not a file path")
        blocking = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
        if blocking is not None:
            raise SpecdenoiseError(f"{option} {path}: {blocking} is a file, not a directory")
        for in_option, in_path in given_inputs.items():
            if path.resolve() == in_path.resolve():
                raise SpecdenoiseError(
                    f"{option} {path}: is the {in_option} input; refusing to overwrite an input"
                )
        if path.resolve() in seen:
            raise SpecdenoiseError(f"{option} {path}: is also {seen[path.resolve()]}")
        seen[path.resolve()] = option
