"""The workflow on a real SLURM: a single-node cluster started for this module.

What runs through SLURM: the whole smoke workflow (renders, training, the per-view
`view_batch` groups, tables), with the cluster profile workflow/profiles/slurm —
grouping included — plus a few overrides that only make a tiny test fast. The renders
are also made by a local run (workflow/profiles/default, `--until` the four render
rules), side by side; they must be bit-identical (fixed seeds, box filter). Two
separate tiny workflows check that a job failing inside SLURM fails the run, with
SLURM's status in the log, and that the profile's `retries` resubmits a job that
fails once.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from specdenoise.exr import read_exr

sys.path.insert(0, str(Path(__file__).parent / "slurm"))
from cluster import LocalSlurm, SlurmUnavailable, ensure_installed
from submissions import count_jobs, count_submissions, dry_run

pytestmark = [pytest.mark.slurm, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
SNAKEFILE = REPO / "Snakefile"
SMOKE = REPO / "config" / "smoke.yaml"
FAILING_SNAKEFILE = Path(__file__).parent / "slurm" / "failing" / "Snakefile"
FLAKY_SNAKEFILE = Path(__file__).parent / "slurm" / "flaky" / "Snakefile"
RENDER_RULES = ["render_noisy", "render_noisy_realization", "render_reference", "render_aux"]
# A hang guard, not a speed target: the smoke run through SLURM fit in 600 s on the AMD
# machines of earlier rounds and took over 10 min on a 2.0 GHz Xeon of the same 2-core kind.
RUN_TIMEOUT_S = 1500
# Test-only overrides of the cluster profile: one node with its CPUs, no waiting for
# a network file system, no resubmission, status checks soon after submission.
SLURM_TEST_ARGS = [
    "--slurm-init-seconds-before-status-checks", "2",
    "--latency-wait", "5",
    "--retries", "0",
]  # fmt: skip
SUBMITTED = re.compile(r"has been submitted with SLURM jobid (\d+)")


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    try:
        ensure_installed()
    except SlurmUnavailable as err:
        pytest.skip(str(err))
    cluster = LocalSlurm(tmp_path_factory.mktemp("slurm") / "cluster")
    cluster.start()
    try:
        yield cluster
    finally:
        cluster.stop()


def _env() -> dict[str, str]:
    # The jobs call the `specdenoise` CLI: the venv's bin must be on PATH, on the node too.
    return os.environ | {"PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    Path(cmd[cmd.index("--directory") + 1]).mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        return subprocess.Popen(
            cmd,
            cwd=REPO,
            env=_env(),
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def _finish(process: subprocess.Popen, log: Path) -> tuple[int, str]:
    try:
        rc = process.wait(RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        pytest.fail(f"snakemake ran over {RUN_TIMEOUT_S} s: {log.read_text()[-3000:]}")
    return rc, log.read_text()


def _job_state(job_id: str) -> str:
    out = subprocess.run(
        ["scontrol", "show", "job", job_id], capture_output=True, text=True, check=True, timeout=30
    ).stdout
    return re.search(r"JobState=(\S+)", out).group(1)


def _renders(workdir: Path) -> dict[str, Path]:
    root = workdir / "results" / "renders"
    return {str(p.relative_to(root)): p for p in sorted(root.rglob("*.exr"))}


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def test_smoke_workflow_through_slurm_renders_as_a_local_run(slurm, tmp_path, snakemake_cmd):
    smoke = ["-s", str(SNAKEFILE), "--configfile", str(SMOKE)]
    slurm_args = smoke + ["--profile", "workflow/profiles/slurm", "--cores", str(slurm.cpus)]
    slurm_args += SLURM_TEST_ARGS
    dry_run_log = dry_run(smoke + ["--cores", str(slurm.cpus)], cwd=tmp_path)
    expected = count_submissions(dry_run_log)
    # The profile's grouping is in effect, and training is a job of its own.
    assert expected["group render_batch"] >= 1, expected
    assert expected["group view_batch"] >= 1, expected
    assert expected["train_srd"] == 2, expected

    local_args = smoke + ["--until", *RENDER_RULES, "--profile", "workflow/profiles/default"]
    local = _start(snakemake_cmd(tmp_path / "local", *local_args), tmp_path / "local.log")
    on_slurm = _start(snakemake_cmd(tmp_path / "slurm", *slurm_args), tmp_path / "slurm.log")
    slurm_rc, slurm_log = _finish(on_slurm, tmp_path / "slurm.log")
    local_rc, local_log = _finish(local, tmp_path / "local.log")
    assert slurm_rc == 0, slurm_log[-4000:]
    assert local_rc == 0, local_log[-4000:]

    job_ids = SUBMITTED.findall(slurm_log)
    assert len(job_ids) == sum(expected.values()), (expected, job_ids)
    assert len(set(job_ids)) == len(job_ids)
    assert {_job_state(j) for j in job_ids} == {"COMPLETED"}
    assert "SLURM jobid" not in local_log  # the comparison run really is local

    assert (tmp_path / "slurm" / "results" / "tables" / "table2.md").is_file()
    assert (tmp_path / "slurm" / "results" / "models" / "srd" / "srd.onnx").is_file()
    on_cluster, on_machine = _renders(tmp_path / "slurm"), _renders(tmp_path / "local")
    # The local run stops before the references' means; the cluster made them too.
    on_cluster = {k: v for k, v in on_cluster.items() if not k.endswith("/reference.exr")}
    assert on_cluster.keys() == on_machine.keys()
    assert len(on_cluster) == sum(count_jobs(dry_run_log)[r] for r in RENDER_RULES)
    for name, path in on_cluster.items():
        a, b = read_exr(path), read_exr(on_machine[name])
        assert a.keys() == b.keys(), name
        for channel in a:
            assert np.array_equal(_bits(a[channel]), _bits(b[channel])), (
                f"{name}: {channel} differs"
            )


def test_failing_job_fails_the_run_with_slurm_status(slurm, tmp_path, snakemake_cmd):
    args = ["-s", str(FAILING_SNAKEFILE), "--profile", "workflow/profiles/slurm"]
    args += ["--cores", str(slurm.cpus), *SLURM_TEST_ARGS]
    process = _start(snakemake_cmd(tmp_path / "run", *args), tmp_path / "run.log")
    rc, log = _finish(process, tmp_path / "run.log")

    assert rc != 0, log[-3000:]
    failed = re.search(r"SLURM-job '(\d+)' failed, SLURM status is: '(\w+)'", log)
    assert failed is not None, log[-3000:]
    assert failed.group(2) == "FAILED"
    assert _job_state(failed.group(1)) == "FAILED"
    # The other job went through SLURM too, and finished.
    assert (tmp_path / "run" / "ok.txt").read_text() == "ok\n"
    assert not (tmp_path / "run" / "fails.txt").exists()
    assert len(SUBMITTED.findall(log)) == 2


def test_profile_retries_a_job_that_fails_once(slurm, tmp_path, snakemake_cmd):
    # The profile's own `retries` (1): no --retries override here.
    args = ["-s", str(FLAKY_SNAKEFILE), "--profile", "workflow/profiles/slurm"]
    args += ["--cores", str(slurm.cpus), "--slurm-init-seconds-before-status-checks", "2"]
    args += ["--latency-wait", "5"]
    process = _start(snakemake_cmd(tmp_path / "run", *args), tmp_path / "run.log")
    rc, log = _finish(process, tmp_path / "run.log")

    assert rc == 0, log[-3000:]
    job_ids = SUBMITTED.findall(log)
    assert len(job_ids) == 2, log[-3000:]  # submitted, failed, resubmitted
    assert [_job_state(j) for j in job_ids] == ["FAILED", "COMPLETED"]
    assert (tmp_path / "run" / "flaky.txt").read_text() == "second\n"
