import csv
import json
import math
import pathlib

import pytest

from specdenoise import metrics, tables
from specdenoise.__main__ import main
from specdenoise.errors import SpecdenoiseError
from specdenoise.metrics import METRICS, psnr_sum3


def entry(mse, **extra):
    m = {k: 0.1 for k in METRICS}
    m.update(nonfinite=0, mse=mse, mse_sum3=3 * mse, psnr=0.0, **extra)
    # four tiles whose mean is the view's mse; chroma like mse / 100
    spread = [0.5, 1.0, 1.0, 1.5]
    m["tiles"] = {"mse": [mse * f for f in spread], "chroma_mse": [mse * f / 100 for f in spread]}
    return m


def write_view(path, scene, view, methods):
    path.write_text(json.dumps({"scene": scene, "view": view, "methods": methods}))
    return str(path)


@pytest.fixture
def metric_files(tmp_path):
    files = []
    for scene, scale in (("a", 1.0), ("b", 4.0)):
        for i, view in enumerate(("v001", "v002")):
            noisy = {"noisy_16spp": entry(100.0 * scale * (i + 1))}
            denoised = {
                name: entry(k * scale * (i + 1))
                for k, name in enumerate(
                    (
                        "srd",
                        "oidn",
                        "final",
                        "gt_l+oidn_c",
                        "gt_l+srd_c",
                        "gt_c+oidn_l",
                        "gt_c+srd_l",
                        "gt_l+oidn_chromaticity",
                        "gt_l+srd_chromaticity",
                    ),
                    start=1,
                )
            }
            if scene == "b" and view == "v002":
                denoised["final"]["nonfinite"] = 7
            files.append(write_view(tmp_path / f"{scene}_{view}_noisy.json", scene, view, noisy))
            files.append(
                write_view(tmp_path / f"{scene}_{view}_denoised.json", scene, view, denoised)
            )
    floor = [write_view(tmp_path / "a_floor.json", "a", "v000", {metrics.NOISE_FLOOR: entry(0.5)})]
    return files, floor


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_tables_cli(tmp_path, metric_files):
    files, floor = metric_files
    out = tmp_path / "out"
    rc = main(
        [
            "tables",
            "--metrics",
            *files,
            "--noise-floor",
            *floor,
            "--input-spp",
            "16",
            "--table1",
            str(out / "t1.csv"),
            str(out / "t1.md"),
            "--table2",
            str(out / "t2.csv"),
            str(out / "t2.md"),
            "--comparisons",
            str(out / "cmp.csv"),
            str(out / "cmp.md"),
            "--summary",
            str(out / "summary.md"),
        ]
    )
    assert rc == 0
    t1, t2 = read(out / "t1.csv"), read(out / "t2.csv")
    assert [r["scope"] for r in t1] == ["a"] * 9 + ["b"] * 9 + ["all"] * 9
    assert [r["method"] for r in t1[:9]] == [
        "GT.L + Intel.C",
        "GT.L + SRd.C",
        "GT.L + SRd (poster).C",
        "GT.C + Intel.L",
        "GT.C + SRd.L",
        "GT.C + SRd (poster).L",
        "GT.L + Intel.C (chromaticity)",
        "GT.L + SRd.C (chromaticity)",
        "GT.L + SRd (poster).C (chromaticity)",
    ]
    # no poster model in these files: its rows say so instead of inventing numbers
    assert t1[2]["n_views"] == "0" and t1[2]["note"] == "no metrics"
    comparisons = {(r["scope"], r["comparison"]): r for r in read(out / "cmp.csv")}
    final_vs_oidn = comparisons[("all", "Final vs OIDN (display MSE)")]
    # final's error is 3/2 of oidn's on every tile: -1.76 dB, an interval that excludes 0
    assert float(final_vs_oidn["gain_db"]) == pytest.approx(10 * math.log10(2 / 3))
    assert final_vs_oidn["verdict"] == "B better"
    assert float(final_vs_oidn["high_db"]) < 0
    assert ("all", "Final vs Final (poster) (display MSE)") not in comparisons
    assert "Can the references rank chroma?" in (out / "cmp.md").read_text()
    rows = {(r["scope"], r["method"]): r for r in t2}
    # Mean over the two views of a: (1 + 2) / 2 for SRd; over all four views (1+2+4+8)/4.
    assert float(rows[("a", "SRd")]["mse"]) == pytest.approx(1.5)
    assert float(rows[("all", "SRd")]["mse"]) == pytest.approx(3.75)
    # Every row keeps the seed's identity PSNR = 10·log10(3·255²/MSE_sum3).
    for r in t1 + t2:
        if r["n_views"] != "0":
            assert float(r["psnr"]) == pytest.approx(psnr_sum3(float(r["mse_sum3"])))
    assert (
        rows[("all", "OptiX")]["note"] == tables.OPTIX_MISSING
        and rows[("all", "OptiX")]["n_views"] == "0"
    )
    assert rows[("b", "Final (OIDN.L + SRd.C)")]["nonfinite"] == "7"
    assert "non-finite" in rows[("b", "Final (OIDN.L + SRd.C)")]["note"]
    floor_label = tables.table2_rows(16)[-1][0]
    assert rows[("a", floor_label)]["n_views"] == "1" and rows[("b", floor_label)]["n_views"] == "0"
    assert [r["method"] for r in t2 if r["scope"] == "a"][-1] == floor_label
    md = (out / "t2.md").read_text()
    assert "## Scene `a`" in md and "## All test views" in md and "| Noisy (16 spp) |" in md
    assert "PSNR" in (out / "summary.md").read_text()


def test_aggregate_psnr_from_mean_mse():
    row = tables.aggregate([entry(10.0), entry(30.0)])
    assert row["mse"] == 20.0 and row["psnr"] == pytest.approx(10 * math.log10(255**2 / 20.0))


def test_bad_metrics_file_names_it(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(SpecdenoiseError, match="bad.json"):
        metrics.load_metrics([str(bad)])


def test_duplicate_method_of_a_view_is_an_error(tmp_path):
    a = write_view(tmp_path / "a.json", "s", "v000", {"srd": entry(1.0)})
    b = write_view(tmp_path / "b.json", "s", "v000", {"srd": entry(2.0)})
    with pytest.raises(SpecdenoiseError, match="b.json"):
        metrics.merge_views(metrics.load_metrics([a, b]))


def test_the_references_quality_is_judged_against_oidns_error_without_their_noise():
    def row(scope, method, chroma, dual=""):
        return {
            "scope": scope,
            "method": method,
            "n_views": 3,
            "chroma_mse": chroma,
            "chroma_mse_dual": dual,
        }

    floor = "Reference halves (reference_a vs reference_b; the reference has ≈ ¼ of it)"
    table2 = [
        # the reference's own chroma MSE is 4e-4 / 4 = 1e-4 in both scopes
        row("a", floor, 4e-4),
        row("a", "Intel (OIDN)", 6e-4, 5e-4),
        row("b", floor, 4e-4),
        row("b", "Intel (OIDN)", 6e-4),  # no halves: plain error
    ]
    quality = {q["scope"]: q for q in tables.reference_quality_rows(table2)}
    assert quality["a"]["ratio"] == pytest.approx(0.2)  # 1e-4 / 5e-4, the dual error
    assert quality["b"]["ratio"] == pytest.approx(1 / 6)  # 1e-4 / 6e-4
    text = tables.comparisons_markdown([], list(quality.values()))
    assert "| a | 1.000e-04 | 6.000e-04 | 5.000e-04 | 0.200 | yes |" in text
    assert "| b | 1.000e-04 | 6.000e-04 | – | 0.167 | yes |" in text


def test_the_bootstrap_seed_moves_the_intervals_not_the_gains(tmp_path, metric_files):
    files, floor = metric_files
    # Final's tile errors no longer a fixed multiple of OIDN's: its interval has a width.
    for path in files:
        view = json.loads(pathlib.Path(path).read_text())
        if "final" in view["methods"]:
            tiles = view["methods"]["final"]["tiles"]
            tiles["mse"] = [e * f for e, f in zip(tiles["mse"], (0.6, 1.3, 0.9, 1.2), strict=True)]
            pathlib.Path(path).write_text(json.dumps(view))

    def final_vs_oidn(seed):
        out = tmp_path / f"seed{seed}"
        args = ["tables", "--metrics", *files, "--noise-floor", *floor, "--input-spp", "16"]
        for flag, names in (
            ("--table1", ("t1.csv", "t1.md")),
            ("--table2", ("t2.csv", "t2.md")),
            ("--comparisons", ("cmp.csv", "cmp.md")),
        ):
            args += [flag, *(str(out / n) for n in names)]
        args += ["--summary", str(out / "summary.md"), "--bootstrap-seed", str(seed)]
        assert main(args) == 0
        rows = {(r["scope"], r["comparison"]): r for r in read(out / "cmp.csv")}
        return rows[("all", "Final vs OIDN (display MSE)")]

    first, again, other = final_vs_oidn(0), final_vs_oidn(0), final_vs_oidn(12345)
    assert first == again
    assert first["gain_db"] == other["gain_db"]
    assert float(first["low_db"]) < float(first["high_db"])
    assert (first["low_db"], first["high_db"]) != (other["low_db"], other["high_db"])
