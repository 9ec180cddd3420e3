"""Per-frame compute time of a job, written beside its output (``--timing JSON``).

A renderer user who keeps the scene and the models loaded pays, per frame, only the
*compute*: Mitsuba's sampling (not the scene build or the JIT compilation of its
kernels), OIDN's input preparation and filter execution (not its device and filter
set-up), SRd's input features and network (not the model load), the composition. Job
wall time (Snakemake's ``benchmark:`` TSV) adds what a pipeline of processes pays once
per job: process start, imports, loading, JIT, file I/O. The runtime tables show both
(:mod:`specdenoise.runtime`).

The file: ``{"stage": …, "compute_seconds": …, "parts": {name: seconds, …}}``; the
parts say where the compute went and what one-time set-up was measured apart from it.
Timings never go into the EXR files, which stay byte-identical for one config.
"""

from __future__ import annotations

import json
import math

from specdenoise.errors import SpecdenoiseError
from specdenoise.files import write_json_atomic


def timing_record(stage: str, compute_seconds: float, **parts: float) -> dict:
    """The timing JSON's content."""
    return {
        "stage": stage,
        "compute_seconds": float(compute_seconds),
        "parts": {k: float(v) for k, v in parts.items()},
    }


def write_timing(path: str | None, stage: str, compute_seconds: float, **parts: float) -> None:
    """Write the timing JSON (nothing when ``path`` is None)."""
    if path is None:
        return
    write_json_atomic(path, timing_record(stage, compute_seconds, **parts))


def read_compute_seconds(path: str) -> float:
    """``compute_seconds`` of a timing JSON; a clear error naming the file otherwise."""
    try:
        with open(path) as f:
            seconds = json.load(f)["compute_seconds"]
    except OSError as exc:
        raise SpecdenoiseError(f"{path}: cannot read timing ({exc})") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise SpecdenoiseError(f"{path}: not a timing JSON (need compute_seconds)") from exc
    if not isinstance(seconds, int | float) or not (math.isfinite(seconds) and seconds >= 0):
        raise SpecdenoiseError(f"{path}: compute_seconds {seconds!r} is not a finite number ≥ 0")
    return float(seconds)


def add_timing_option(parser, per_frame: bool = False) -> None:
    """``per_frame``: one JSON per input frame (a list, as the command's other per-frame
    paths)."""
    parser.add_argument(
        "--timing",
        metavar="JSON",
        nargs="+" if per_frame else None,
        help="write the job's per-frame compute seconds here (specdenoise.timing)"
        + ("; one file per --color input" if per_frame else ""),
    )
