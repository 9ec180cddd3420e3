"""Snakemake's re-evaluation timers, as the Snakefile patches them
(specdenoise.snakemake_scheduler): one pending timer, not one chain per job event."""

import subprocess
import threading

import pytest
from snakemake.scheduling.job_scheduler import JobScheduler

from specdenoise.snakemake_scheduler import coalesce_reevaluation_timers


class FakeScheduler:
    """What the patched method touches: the semaphore each timer releases."""

    def __init__(self):
        self._open_jobs = threading.Semaphore(0)

    def passes(self) -> int:
        """How many scheduling passes the timers have asked for so far."""
        n = 0
        while self._open_jobs.acquire(blocking=False):
            n += 1
        return n


@pytest.fixture(scope="module")
def reevaluate():
    assert coalesce_reevaluation_timers()
    assert coalesce_reevaluation_timers()  # a second call leaves the one patch
    return JobScheduler._schedule_reevalutation


@pytest.fixture
def timers(monkeypatch):
    """threading.Timer replaced by one that only records: the test fires it, so no
    assertion waits on a real clock (a loaded machine fires real timers late)."""
    created = []

    class RecordedTimer:
        def __init__(self, interval, function):
            self.interval, self.function = interval, function
            self.daemon = self.started = False
            created.append(self)

        def start(self):
            self.started = True

    monkeypatch.setattr(threading, "Timer", RecordedTimer)
    return created


def test_many_requests_while_one_is_pending_give_one_pass(reevaluate, timers):
    scheduler = FakeScheduler()
    for _ in range(50):
        reevaluate(scheduler, 0.2)
    assert len(timers) == 1 and timers[0].started and timers[0].interval == 0.2
    timers[0].function()
    assert scheduler.passes() == 1
    reevaluate(scheduler, 0.1)  # once it has fired, a new request arms a new timer
    assert len(timers) == 2 and timers[1].interval == 0.1


def test_a_sooner_request_is_not_held_back_by_a_later_timer(reevaluate, timers):
    scheduler = FakeScheduler()
    reevaluate(scheduler, 5.0)
    reevaluate(scheduler, 0.05)
    assert [t.interval for t in timers] == [5.0, 0.05]
    timers[1].function()
    assert scheduler.passes() == 1


def test_timers_are_daemon_threads(reevaluate, timers):
    """A run's end must not wait for a timer nobody needs any more."""
    reevaluate(FakeScheduler(), 5.0)
    assert len(timers) == 1 and timers[0].daemon


SNAKEFILE = """
import os

if os.environ.get("COALESCE") == "1":
    from specdenoise.snakemake_scheduler import coalesce_reevaluation_timers

    coalesce_reevaluation_timers()


rule all:
    input:
        "threads.txt",
        expand("wait/{i}.txt", i=range(3)),


rule quick:
    output:
        "quick/{i}.txt",
    shell:
        "touch {output}"


# Runs while the wait jobs are ready and wait for the one core: what a training does in
# the default run. It counts the threads of the Snakemake process that started it.
rule probe:
    input:
        expand("quick/{i}.txt", i=range(40)),
    output:
        "threads.txt",
    priority: 1
    shell:
        "sleep 3; ls /proc/$PPID/task | wc -l > {output}"


rule wait:
    input:
        expand("quick/{i}.txt", i=range(40)),
    output:
        "wait/{i}.txt",
    shell:
        "touch {output}"
"""


@pytest.mark.parametrize("coalesce", [False, True])
def test_scheduler_threads_during_a_long_job(tmp_path, snakemake_cmd, venv_env, coalesce):
    """Stock Snakemake: every one of the 40 job events before the long job left a timer
    chain running through it (≈ 40 threads); patched, one."""
    (tmp_path / "Snakefile").write_text(SNAKEFILE)
    env = venv_env | {"COALESCE": "1" if coalesce else "0"}
    cmd = snakemake_cmd(tmp_path, "-s", str(tmp_path / "Snakefile"), "--cores", "1", "-q")
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    threads = int((tmp_path / "threads.txt").read_text())
    if coalesce:
        assert threads <= 8
    else:  # the storm the patch is for; if Snakemake stops it, the patch can go
        assert threads >= 30
