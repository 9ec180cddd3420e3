"""Hostile bytes: random data, truncations and byte mutations of a valid EXR never give a
traceback or a partial output, from the reader or from `specdenoise denoise`."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from specdenoise import exr
from specdenoise.__main__ import main

H, W = 12, 16


@pytest.fixture(scope="module")
def valid_bytes(tmp_path_factory):
    path = tmp_path_factory.mktemp("valid") / "valid.exr"
    rgb = np.random.default_rng(0).uniform(0.0, 2.0, (H, W, 3)).astype(np.float32)
    exr.write_exr(path, exr.unstack(rgb, exr.COLOR), {"spp": 16})
    return path.read_bytes()


def mutated(data: bytes, cut: int, flips: list[tuple[int, int]]) -> bytes:
    out = bytearray(data[: max(0, min(cut, len(data)))])
    for position, value in flips:
        if out:
            out[position % len(out)] = value
    return bytes(out)


FUZZ = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
mutations = st.tuples(
    st.integers(0, 5000),
    st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=8),
)


@FUZZ
@given(mutation=mutations)
def test_reader_raises_only_its_own_error(tmp_path, valid_bytes, mutation):
    path = tmp_path / "fuzzed.exr"
    path.write_bytes(mutated(valid_bytes, *mutation))
    try:
        channels = exr.read_exr(path)
    except exr.ExrError as exc:
        assert str(path) in str(exc)
    else:  # a mutation the format tolerates: still well-formed arrays
        assert all(a.ndim == 2 for a in channels.values())


@FUZZ
@given(data=st.binary(max_size=600))
def test_random_bytes_are_not_an_exr(tmp_path, data):
    path = tmp_path / "random.exr"
    path.write_bytes(data)
    with pytest.raises(exr.ExrError, match="random.exr"):
        exr.read_rgb(path)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(mutation=mutations)
def test_denoise_cli_exits_cleanly_and_writes_all_or_nothing(
    tmp_path, valid_bytes, mutation, capsys
):
    src, out = tmp_path / "in.exr", tmp_path / "out.exr"
    src.write_bytes(mutated(valid_bytes, *mutation))
    out.unlink(missing_ok=True)
    rc = main(
        ["denoise", "--color", str(src), "--method", "oidn", "--threads", "1", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc == 0:
        assert np.all(np.isfinite(exr.read_rgb(out)))
    else:
        assert rc == 2 and not out.exists()
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def header_length(data: bytes) -> int:
    """Bytes of the EXR header: magic, version, attributes up to the empty name."""
    position = 8
    while data[position] != 0:
        name_end = data.index(0, position)
        type_end = data.index(0, name_end + 1)
        size = int.from_bytes(data[type_end + 1 : type_end + 5], "little")
        position = type_end + 5 + size
    return position + 1


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    flips=st.lists(
        st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=4
    )
)
def test_header_mutations_never_give_a_traceback(tmp_path, valid_bytes, flips, capfd):
    """Bytes changed inside the header only (attribute names, types, sizes, windows)."""
    length = header_length(valid_bytes)
    data = bytearray(valid_bytes)
    for where, value in flips:
        data[int(where * length)] = value
    src, out = tmp_path / "in.exr", tmp_path / "out.exr"
    src.write_bytes(bytes(data))
    out.unlink(missing_ok=True)
    argv = ["denoise", "--color", str(src), "--method", "oidn", "--threads", "1", "--out"]
    rc = main([*argv, str(out)])
    err = capfd.readouterr().err  # file descriptor 2 too: what OpenEXR's C core prints
    assert "Traceback" not in err
    if rc == 0:
        assert np.all(np.isfinite(exr.read_rgb(out)))
    else:
        assert rc == 2 and not out.exists()
        assert len(err.strip().splitlines()) == 1 and "in.exr" in err
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
