"""Atomic file output: write to a temporary name in the target folder, then rename,
so a failed or killed step never leaves a partial file behind."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``,
    on any exception it is removed. ``suffix`` keeps an extension a writer may need."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=path.parent
    )
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp creates 0600; give the result the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | os.PathLike, data) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def csv_text(rows, columns) -> str:
    """Rows (dicts) as CSV text with the given column order; missing keys stay empty."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def write_csv_atomic(path: str | os.PathLike, rows, columns) -> None:
    write_text_atomic(path, csv_text(rows, columns))


def check_output_paths(outputs: dict[str, str | None], inputs: dict[str, str | None]) -> None:
    """Refuse outputs that would destroy an input, collide, or cannot be files.

    ``outputs`` and ``inputs`` map option names (``--out``) to paths (None: not given).
    """
    from specdenoise.errors import SpecdenoiseError

    given_inputs = {opt: Path(p) for opt, p in inputs.items() if p}
    seen: dict[Path, str] = {}
    for option, value in outputs.items():
        if value is None:
            continue
        if not str(value).strip():
            raise SpecdenoiseError(f"{option}: empty path")
        path = Path(value)
        if path.is_dir():
            raise SpecdenoiseError(f"{option} {path}: is a directory, not a file path")
        for in_option, in_path in given_inputs.items():
            if path.resolve() == in_path.resolve():
                raise SpecdenoiseError(
                    f"{option} {path}: is the {in_option} input; refusing to overwrite an input"
                )
        if path.resolve() in seen:
            raise SpecdenoiseError(f"{option} {path}: is also {seen[path.resolve()]}")
        seen[path.resolve()] = option
