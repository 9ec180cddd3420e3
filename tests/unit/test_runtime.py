import csv
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from specdenoise import color, metrics, runtime
from specdenoise.__main__ import main
from specdenoise.errors import SpecdenoiseError
from specdenoise.metrics import RELMSE_EPSILON
from specdenoise.timing import read_compute_seconds, write_timing

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def tsv(path, seconds):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        HEADER + f"{seconds:.2f}\t0:00:00\t100.0\t200.0\t50.0\t60.0\t0.00\t0.00\t0.00\t0.00\n"
    )
    return str(path)


def timing(benchmark_tsv, share):
    """The timing JSON beside a benchmark TSV: compute = ``share`` of its wall seconds."""
    path = benchmark_tsv.removesuffix(".tsv") + ".json"
    compute = share * runtime.read_benchmark_seconds(benchmark_tsv)
    write_timing(path, "test", compute)
    return path


def test_timing_files_are_checked(tmp_path):
    good = tmp_path / "t.json"
    write_timing(str(good), "render", 0.5, render=0.6, jit=0.1)
    assert read_compute_seconds(str(good)) == 0.5
    for name, text in (("broken.json", "{"), ("other.json", '{"seconds": 1}')):
        (tmp_path / name).write_text(text)
        with pytest.raises(SpecdenoiseError, match=name):
            read_compute_seconds(str(tmp_path / name))
    write_timing(str(tmp_path / "negative.json"), "render", -1.0)
    with pytest.raises(SpecdenoiseError, match="negative.json.*finite number"):
        read_compute_seconds(str(tmp_path / "negative.json"))


def test_benchmark_reads_wall_seconds_not_cpu_time(tmp_path):
    assert runtime.read_benchmark_seconds(tsv(tmp_path / "a.tsv", 1.25)) == 1.25
    bad = tmp_path / "bad.tsv"
    bad.write_text("x\ty\n1\t2\n")
    with pytest.raises(SpecdenoiseError, match="bad.tsv"):
        runtime.read_benchmark_seconds(str(bad))
    empty = tmp_path / "empty.tsv"
    empty.write_text(HEADER)
    with pytest.raises(SpecdenoiseError, match="no measurement"):
        runtime.read_benchmark_seconds(str(empty))


def test_equal_error_interpolates_inside_and_extrapolates_outside():
    spp, err = [4, 16, 64], [1.0, 0.25, 0.0625]  # exact 1/spp
    x, extrapolated = runtime.equal_error(spp, err, 0.5)
    assert x == pytest.approx(8.0) and not extrapolated
    x, extrapolated = runtime.equal_error(spp, err, 0.01)
    assert x == pytest.approx(400.0) and extrapolated
    x, extrapolated = runtime.equal_error(spp, err, 4.0)
    assert x == pytest.approx(1.0) and extrapolated
    assert math.isnan(runtime.equal_error([16], [0.1], 0.05)[0])
    assert math.isnan(runtime.equal_error([4, 16], [0.1, 0.2], 0.01)[0])  # error rising with spp


@settings(max_examples=50, deadline=None)
@given(st.floats(-3.0, -0.2), st.floats(1e-4, 1e2), st.floats(-6, 6))
def test_equal_error_inverts_a_power_law(slope, scale, log_target):
    spp = [4, 16, 64, 256]
    err = [scale * s**slope for s in spp]
    target = scale * math.exp(log_target) ** slope  # the error at spp = e^log_target
    x, _ = runtime.equal_error(spp, err, target)
    assert x == pytest.approx(math.exp(log_target), rel=1e-6)


def test_interpolate_loglog():
    assert runtime.interpolate_loglog([1, 4], [2.0, 8.0], 2.0) == pytest.approx(4.0)
    assert runtime.interpolate_loglog([1, 4], [2.0, 8.0], 16.0) == pytest.approx(32.0)
    assert math.isnan(runtime.interpolate_loglog([1, 4], [2.0, 8.0], math.nan))


def metrics_file(path, view, methods):
    path.write_text(
        json.dumps(
            {"scene": "s", "view": view, "methods": {m: {"relmse": e} for m, e in methods.items()}}
        )
    )
    return str(path)


def test_runtime_cli_end_to_end(tmp_path):
    b = tmp_path / "benchmarks"
    views = ["v001", "v002"]
    times = {
        f"noisy_{spp}spp": {v: [tsv(b / "render_noisy" / v / f"{spp}.tsv", sec)] for v in views}
        for spp, sec in ((4, 1.0), (16, 4.0))
    }
    common = {
        v: [tsv(b / "render_noisy" / v / "16.tsv", 4.0), tsv(b / "render_aux" / f"{v}.tsv", 0.5)]
        for v in views
    }
    times["srd"] = {v: common[v] + [tsv(b / "srd" / f"{v}.tsv", 1.0)] for v in views}
    times["oidn"] = {v: [common[v][0], tsv(b / "oidn" / f"{v}.tsv", 1.5)] for v in views}
    times["final"] = {
        v: times["srd"][v] + [times["oidn"][v][1], tsv(b / "compose" / f"{v}.tsv", 0.5)]
        for v in views
    }
    times["reference"] = {
        "v000": [tsv(b / "render_reference" / f"v000_{h}.tsv", 10.0) for h in "ab"]
    }
    # Each job's compute: a tenth of a render's wall time, a fiftieth of a denoiser's.
    compute = {
        method: {v: [timing(p, 0.1 if "render" in p else 0.02) for p in ps] for v, ps in vs.items()}
        for method, vs in times.items()
    }
    plan = {
        "input_spp": 16,
        "reference_spp": 256,
        "ladder": [4, 16],
        "times": times,
        "compute": compute,
    }
    files = [
        metrics_file(
            tmp_path / f"{v}.json",
            v,
            {"noisy_4spp": 0.4, "noisy_16spp": 0.1, "srd": 0.05, "oidn": 0.02, "final": 0.01},
        )
        for v in views
    ]
    floor = [metrics_file(tmp_path / "floor.json", "v000", {"reference_halves": 0.024})]
    out = tmp_path / "out"
    rc = main(
        [
            "runtime",
            "--scene",
            "s",
            "--plan",
            json.dumps(plan),
            "--metrics",
            *files,
            "--noise-floor",
            *floor,
            "--csv",
            str(out / "r.csv"),
            "--md",
            str(out / "r.md"),
            "--png",
            str(out / "r.png"),
            "--svg",
            str(out / "r.svg"),
        ]
    )
    assert rc == 0
    with open(out / "r.csv", newline="") as f:
        rows = {r["method"]: r for r in csv.DictReader(f)}
    final = rows["final"]
    assert float(final["seconds"]) == pytest.approx(4.0 + 0.5 + 1.0 + 1.5 + 0.5)
    # Error ∝ 1/spp on this ladder: 0.01 needs 160 spp, 10× the input, extrapolated.
    assert float(final["equal_error_spp"]) == pytest.approx(160.0)
    assert float(final["speedup_spp"]) == pytest.approx(10.0)
    assert float(final["equal_error_seconds"]) == pytest.approx(40.0)  # time ∝ spp on this ladder
    assert float(final["speedup_seconds"]) == pytest.approx(40.0 / 7.5)
    # Compute: 0.1 × (noisy 4.0 + aux 0.5) + 0.02 × (SRd 1.0 + OIDN 1.5 + compose 0.5);
    # the ladder's compute is 0.1 s at 4 spp and ∝ spp.
    assert float(final["compute_seconds"]) == pytest.approx(0.45 + 0.06)
    assert float(final["equal_error_compute_seconds"]) == pytest.approx(4.0)
    assert float(final["speedup_compute"]) == pytest.approx(4.0 / 0.51)
    assert final["extrapolated"] == "True" and "extrapolated" in final["note"]
    assert rows["oidn"]["extrapolated"] == "True"
    # The reference (mean of two halves) carries ¼ of the halves' mutual error; both halves' time.
    assert float(rows["reference"]["error"]) == pytest.approx(0.006)
    assert float(rows["reference"]["seconds"]) == 20.0
    assert (out / "r.png").stat().st_size > 1000 and (
        out / "r.svg"
    ).read_text().lstrip().startswith("<?xml")
    assert "| Final |" in (out / "r.md").read_text()


def test_bad_plan_is_a_clear_error(tmp_path, capsys):
    rc = main(
        [
            "runtime",
            "--scene",
            "s",
            "--plan",
            "{}",
            "--metrics",
            "x.json",
            "--csv",
            "a",
            "--md",
            "b",
            "--png",
            "c.png",
            "--svg",
            "d.svg",
        ]
    )
    assert rc == 2 and "--plan" in capsys.readouterr().err


def rung_plan(tmp_path, reference_rung):
    b = tmp_path / "benchmarks"
    ladder = {4: 1.0, 16: 4.0}
    times = {
        f"noisy_{spp}spp": {"v0": [tsv(b / f"noisy_{spp}.tsv", sec)]} for spp, sec in ladder.items()
    }
    halves = [tsv(b / f"reference_{h}.tsv", 16.0) for h in "ab"]
    times["reference"] = {"v0": halves}
    times["reference_half"] = {"v0": halves[:1]}
    times["final"] = {"v0": [times["noisy_16spp"]["v0"][0], tsv(b / "final.tsv", 1.0)]}
    compute = {
        m: {v: [timing(p, 0.5) for p in ps] for v, ps in vs.items()} for m, vs in times.items()
    }
    return {
        "input_spp": 16,
        "reference_spp": 2 * reference_rung,
        "ladder": list(ladder),
        "reference_rung": reference_rung,
        "times": times,
        "compute": compute,
    }


def test_an_independent_reference_half_is_the_ladders_top_rung(tmp_path):
    # Error = 0.4·4/spp on the ladder; reference_a against the halves' mean scores ¼ of the
    # halves' mutual error, 0.0125, so the half itself (64 spp) has 0.025: on the same law.
    views = [
        {
            "view": "v0",
            "methods": {
                "noisy_4spp": {"relmse_dual": 0.4},
                "noisy_16spp": {"relmse_dual": 0.1},
                "reference_half": {"relmse": 0.0125, "relmse_dual": 0.0},
                "final": {"relmse_dual": 0.04},
            },
        }
    ]
    plan = rung_plan(tmp_path, 64)
    rows = {r["method"]: r for r in runtime.runtime_rows("s", plan, views, [], "relmse_dual")}
    assert rows["reference_half"]["error"] == pytest.approx(0.025)
    assert rows["reference_half"]["spp"] == 64 and rows["reference_half"]["seconds"] == 16.0
    assert rows["reference"]["error"] == pytest.approx(0.0125)  # the mean of both halves
    final = rows["final"]
    assert final["equal_error_spp"] == pytest.approx(40.0) and not final["extrapolated"]
    # Time along the ladder, log–log between 16 spp (4 s) and the half's 64 spp (16 s).
    assert final["equal_error_seconds"] == pytest.approx(10.0)
    # Without the rung the same error lies beyond the ladder.
    plan.pop("reference_rung")
    rows = {r["method"]: r for r in runtime.runtime_rows("s", plan, views, [], "relmse_dual")}
    assert "reference_half" not in rows and rows["final"]["extrapolated"]


def test_a_reference_half_rung_needs_a_linear_dual_metric_and_a_new_spp(tmp_path):
    scores = {"mse": 1.0, "relmse_dual": 0.1}
    views = [{"view": "v0", "methods": {"noisy_4spp": scores, "noisy_16spp": scores}}]
    with pytest.raises(SpecdenoiseError, match="linear dual metrics"):
        runtime.runtime_rows("s", rung_plan(tmp_path, 64), views, [], "mse")
    with pytest.raises(SpecdenoiseError, match="16 spp is a rung already"):
        runtime.runtime_rows("s", rung_plan(tmp_path, 16), views, [], "relmse_dual")
    # Metrics files made before the rung existed: the error says what to rerun.
    with pytest.raises(SpecdenoiseError, match="forcerun metrics_noisy"):
        runtime.runtime_rows("s", rung_plan(tmp_path, 64), views, [], "relmse_dual")
    # A metrics file that lacks the metric for a method it scores is named as such.
    with pytest.raises(SpecdenoiseError, match="no chroma_relmse_dual of noisy_4spp"):
        runtime.runtime_rows("s", rung_plan(tmp_path, 64), views, [], "chroma_relmse_dual")


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1e-3, 1e3))
def test_reference_a_against_the_mean_is_a_quarter_of_the_halves_mutual_error(seed, scale):
    # The rung's premise, on the metrics' own functions: a − (a + b)/2 = (a − b)/2, and
    # both forms are normalized by the halves' mean (the reference).
    rng = np.random.default_rng(seed)
    a, b = (scale * rng.gamma(2.0, size=(6, 5, 3)).astype(np.float32) for _ in range(2))
    mean = ((a.astype(np.float64) + b) / 2).astype(np.float32)
    mutual = (a.astype(np.float64) - b) ** 2 / (mean.astype(np.float64) ** 2 + RELMSE_EPSILON)
    assert metrics.relmse(a, mean) == pytest.approx(np.mean(mutual) / 4, rel=1e-4)
    chroma = metrics.linear_yuv_error_maps(a, mean)["chroma_relmse"]
    uv = color.rgb_to_yuv(a.astype(np.float64) - b)[..., 1:]
    y_ref = color.rgb_to_yuv(mean.astype(np.float64))[..., 0]
    expected = np.sum(uv**2, axis=-1) / (y_ref**2 + RELMSE_EPSILON) / 4
    np.testing.assert_allclose(chroma, expected, rtol=1e-4, atol=1e-12)
