"""EXR reading and writing: the project's interchange format, in one place.

Channel names follow the OpenEXR convention:

* color: ``R, G, B``
* aux:   ``albedo.R, albedo.G, albedo.B, N.X, N.Y, N.Z, Z``

``N`` holds unit world-space shading normals; ``Z`` holds the distance from the
camera along the primary ray (Mitsuba's ``depth`` AOV). Pixels are float32.

Writes are atomic (temporary file in the target folder, then ``os.replace``) so
that a killed job never leaves a half-written EXR for Snakemake to trust.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np
import OpenEXR

from specdenoise.errors import SpecdenoiseError
from specdenoise.files import atomic_path, write_error_reason

COLOR = ("R", "G", "B")
ALBEDO = ("albedo.R", "albedo.G", "albedo.B")
NORMAL = ("N.X", "N.Y", "N.Z")
DEPTH = ("Z",)
AUX = ALBEDO + NORMAL + DEPTH

# Groups of channels a model or user may ask for, by feature name.
FEATURE_CHANNELS = {"color": COLOR, "albedo": ALBEDO, "normal": NORMAL, "depth": DEPTH}
# The last part of each feature's channel names: a layer of another name holds them as
# ``<layer>.<suffix>`` (Mitsuba's ``aov`` integrator writes ``<aov name>.X`` …, its depth
# ``<aov name>.T``; Blender's layers ``<layer>.R`` …).
FEATURE_SUFFIXES = {
    f: tuple(n.rsplit(".", 1)[-1] for n in names) for f, names in FEATURE_CHANNELS.items()
}


META_PREFIX = "specdenoise:"


def set_threads(threads: int) -> None:
    """Threads of OpenEXR's (de)compression, for every read and write after this call
    (0: all cores). OpenEXR's own default is none: a 1920×1080 aux file read in 0.20–0.26 s
    serially, 0.12–0.14 s on 2 threads. Files are byte-identical for any count."""
    OpenEXR.set_global_thread_count(threads if threads > 0 else os.cpu_count() or 1)


# Standard OpenEXR attributes that describe where the image sits (windows), the camera
# and the colorimetry: they hold for a denoised version of the image too, so
# ``specdenoise denoise`` keeps them. Structure (channels, compression, tiles) does not.
CARRIED_ATTRIBUTES = (
    "dataWindow",
    "displayWindow",
    "pixelAspectRatio",
    "screenWindowCenter",
    "screenWindowWidth",
    "chromaticities",
    "whiteLuminance",
    "adoptedNeutral",
    "worldToCamera",
    "worldToNDC",
    "owner",
    "comments",
    "capDate",
    "utcOffset",
    "longitude",
    "latitude",
    "altitude",
    "focus",
    "expTime",
    "aperture",
    "isoSpeed",
    "framesPerSecond",
    "timeCode",
    "keyCode",
    "envmap",
    "wrapmodes",
    "multiView",
)


class ExrError(SpecdenoiseError):
    """A file is unreadable or lacks what the caller needs; the message names the file."""


def write_exr(
    path: str | os.PathLike,
    channels: dict[str, np.ndarray],
    metadata: dict | None = None,
    attributes: dict | None = None,
) -> None:
    """Write named H×W float32 channels to ``path`` atomically (ZIP compression).

    ``metadata`` (str/int/float values) goes into the header under ``specdenoise:<key>``;
    ``attributes`` are standard header attributes (:func:`read_carried_attributes`).
    """
    try:
        with atomic_path(path, suffix=".exr") as tmp:
            write_exr_into(tmp, channels, metadata, attributes, shown_as=path)
    except OSError as exc:  # the temporary's creation or its rename
        raise ExrError(f"{path}: cannot write ({write_error_reason(exc)})") from None


def write_exr_into(
    tmp: str | os.PathLike,
    channels: dict[str, np.ndarray],
    metadata: dict | None = None,
    attributes: dict | None = None,
    shown_as: str | os.PathLike | None = None,
) -> None:
    """:func:`write_exr` into the temporary ``tmp`` of an atomic writer (the caller's,
    renamed by it); errors name ``shown_as``, the output's own path."""
    path = Path(shown_as or tmp)
    if not channels:
        raise ExrError(f"{path}: refusing to write an EXR with no channels")
    shapes = {name: np.shape(a) for name, a in channels.items()}
    first = next(iter(shapes.values()))
    if len(first) != 2 or any(s != first for s in shapes.values()):
        raise ExrError(f"{path}: channels must all be H×W arrays of one size, got {shapes}")
    # The OpenEXR writer ignores numpy strides and replaces the dict's values:
    # hand it fresh contiguous copies in a dict of its own.
    payload = {
        name: np.ascontiguousarray(a, dtype=np.float32).copy() for name, a in channels.items()
    }
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(attributes or {})
    header.update({META_PREFIX + k: v for k, v in (metadata or {}).items()})
    try:
        OpenEXR.File(header, payload).write(str(tmp))
    except (OSError, RuntimeError) as exc:  # OpenEXR reports a full disk as RuntimeError
        raise ExrError(f"{path}: cannot write ({write_error_reason(exc)})") from None


def read_exr(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every channel of ``path`` as an H×W float32 array, keyed by channel name."""
    path = Path(path)
    if not path.is_file():
        raise ExrError(f"{path}: no such file")
    with library_stderr() as complaints:
        try:
            with OpenEXR.File(str(path), separate_channels=True) as f:
                parts = [
                    {n: np.asarray(ch.pixels, dtype=np.float32) for n, ch in part.channels.items()}
                    for part in f.parts
                ]
        except Exception as exc:  # OpenEXR raises bare RuntimeErrors on corrupt files
            raise ExrError(f"{path}: not a readable EXR file ({exc})") from exc
    # A damaged chunk is only printed by OpenEXR's C core, which then returns no channels.
    if complaints.text:
        reason = complaints.text.splitlines()[0].removeprefix(f"{path}: ")
        raise ExrError(f"{path}: not a readable EXR file ({reason})")
    return merge_parts(parts, path)


class _Captured:
    text = ""


@contextlib.contextmanager
def library_stderr():
    """Capture what C libraries write to file descriptor 2 meanwhile (``.text``), so a
    problem becomes one error line instead of a stray message plus an error."""
    captured = _Captured()
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.text = sink.read().decode(errors="replace").strip()


def merge_parts(parts: list[dict[str, np.ndarray]], path) -> dict[str, np.ndarray]:
    """One channel dict from a multi-part file (e.g. beauty and aux in separate parts);
    a channel name in two parts, or channels of different sizes, is an error."""
    merged: dict[str, np.ndarray] = {}
    for channels in parts:
        for name, pixels in channels.items():
            if name in merged:
                raise ExrError(
                    f"{path}: channel {name} is in more than one of its {len(parts)} parts; "
                    "write one part per file"
                )
            first_name, first = next(iter(merged.items()), (name, pixels))
            if pixels.shape != first.shape:
                raise ExrError(
                    f"{path}: channel {name} is {pixels.shape[1]}×{pixels.shape[0]} but "
                    f"{first_name} is {first.shape[1]}×{first.shape[0]} (subsampled channels "
                    "or parts of different sizes are not supported)"
                )
            merged[name] = pixels
    return merged


def read_metadata(path: str | os.PathLike) -> dict:
    """The ``specdenoise:*`` header attributes of ``path``, without the prefix."""
    try:
        with library_stderr(), OpenEXR.File(str(path), header_only=True) as f:
            # Copy inside the block: the header dict is emptied when the file closes.
            return {
                k[len(META_PREFIX) :]: v for k, v in f.header().items() if k.startswith(META_PREFIX)
            }
    except Exception as exc:
        raise ExrError(f"{path}: not a readable EXR file ({exc})") from exc


def read_carried_attributes(path: str | os.PathLike) -> dict:
    """The :data:`CARRIED_ATTRIBUTES` in ``path``'s header, ready for :func:`write_exr`."""
    try:
        with library_stderr(), OpenEXR.File(str(path), header_only=True) as f:
            header = dict(f.header())
    except Exception as exc:
        raise ExrError(f"{path}: not a readable EXR file ({exc})") from exc
    carried = {k: header[k] for k in CARRIED_ATTRIBUTES if k in header}
    for window in ("dataWindow", "displayWindow"):  # read as arrays, written as tuples
        if window in carried:
            carried[window] = tuple(tuple(int(v) for v in corner) for corner in carried[window])
    return carried


def shown(name: str) -> str:
    """A channel name as an error shows it: control characters escaped (a damaged header
    can hold a newline), so that the message stays one line."""
    return name if name.isprintable() else name.encode("unicode_escape").decode("ascii")


def stack(
    channels: dict[str, np.ndarray], names: tuple[str, ...], source: str | os.PathLike
) -> np.ndarray:
    """Stack the named channels into an H×W×C float32 array; a missing one is a clear error."""
    missing = [n for n in names if n not in channels]
    if missing:
        have = ", ".join(shown(n) for n in sorted(channels)) or "none"
        raise ExrError(f"{source}: missing channel(s) {', '.join(missing)} (file has: {have})")
    return np.stack([channels[n] for n in names], axis=-1).astype(np.float32, copy=False)


def feature_channels(feature: str, spec: str) -> tuple[str, ...]:
    """The channel names a user gives for ``feature``: all of them, comma-separated
    (``nn.X,nn.Y,nn.Z``; depth: one name, ``dd.T``), or for a feature of several channels
    the layer that holds them with the usual suffixes (``nn`` → ``nn.X, nn.Y, nn.Z``)."""
    if feature not in FEATURE_CHANNELS:
        raise ExrError(f"unknown feature {feature!r}; known: {', '.join(FEATURE_CHANNELS)}")
    names = tuple(n.strip() for n in spec.split(","))
    count = len(FEATURE_CHANNELS[feature])
    if len(names) == 1 and count > 1 and names[0]:
        names = tuple(f"{names[0]}.{suffix}" for suffix in FEATURE_SUFFIXES[feature])
    if len(names) != count or not all(names) or len(set(names)) != count:
        raise ExrError(
            f"{feature}={spec!r}: need {count} distinct channel name(s), comma-separated"
            + (", or the layer that holds them" if count > 1 else "")
        )
    return names


def likely_layers(channels, feature: str) -> list[str]:
    """Layers of a file's ``channels`` that hold a channel for each of ``feature``'s
    suffixes (X, Y, Z for normals), other than a feature's usual ones: what an error can
    suggest for a file whose renderer named the feature otherwise. Depth (one channel, no
    layer to tell it by) gets none."""
    suffixes = FEATURE_SUFFIXES[feature]
    if len(suffixes) < 2:
        return []
    layers = {name.rsplit(".", 1)[0] for name in channels if "." in name}
    usual = set(FEATURE_CHANNELS.values())  # another feature's channels (albedo.R …) are not it
    return sorted(
        layer
        for layer in layers
        if all(f"{layer}.{suffix}" in channels for suffix in suffixes)
        and tuple(f"{layer}.{suffix}" for suffix in suffixes) not in usual
    )


def unstack(image: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Split an H×W×C array into named channels (the inverse of :func:`stack`)."""
    if image.ndim != 3 or image.shape[-1] != len(names):
        raise ExrError(f"expected an H×W×{len(names)} image for {names}, got shape {image.shape}")
    return {n: image[..., i] for i, n in enumerate(names)}


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read the ``R,G,B`` channels of ``path`` as H×W×3."""
    return stack(read_exr(path), COLOR, path)


def write_rgb(path: str | os.PathLike, rgb: np.ndarray) -> None:
    write_exr(path, unstack(np.asarray(rgb), COLOR))


def read_features(path: str | os.PathLike, features: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Read feature groups (``color``, ``albedo``, ``normal``, ``depth``) from one EXR."""
    unknown = [f for f in features if f not in FEATURE_CHANNELS]
    if unknown:
        raise ExrError(f"unknown feature(s) {unknown}; known: {sorted(FEATURE_CHANNELS)}")
    channels = read_exr(path)
    return {f: stack(channels, FEATURE_CHANNELS[f], path) for f in features}
