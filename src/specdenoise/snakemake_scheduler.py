"""A fix for Snakemake's scheduler waking itself ever more often during a long run.

Snakemake 9's ``JobScheduler`` ends every scheduling pass by arming a
``threading.Timer`` (``--max-jobs-per-timespan``, 1 s by default) whose only effect is
another pass. The pass that timer starts arms the next, so each job event starts a chain
of passes that never stops, and the chains add up: after the default run's ~700 jobs,
the main process ran ≈ 200 passes a second, each re-evaluating the params and input
sizes of every waiting job, and used a third of a core that the two trainings needed
(docs/decisions.md, "Snakemake's scheduler timers"; upstream: snakemake/snakemake#2967).

``coalesce_reevaluation_timers`` keeps at most one such timer pending: a request while
one is pending is already served by it, since it fires no later than the request asks.
The timer is a daemon thread, so the run's end does not wait for it either.
Call it from the Snakefile, before the scheduler starts.
"""

from __future__ import annotations

import logging
import threading
import time

log = logging.getLogger(__name__)

# The JobScheduler method (its name's typo is Snakemake's) that arms the timer.
_METHOD = "_schedule_reevalutation"


def coalesce_reevaluation_timers() -> bool:
    """Patch Snakemake's JobScheduler so that its re-evaluation timers do not pile up.
    Returns False (and warns) where this Snakemake has no such method to patch."""
    try:
        from snakemake.scheduling.job_scheduler import JobScheduler
    except ImportError:
        log.warning(
            "snakemake.scheduling.job_scheduler not found; scheduler timers left as they are"
        )
        return False
    original = getattr(JobScheduler, _METHOD, None)
    if original is None:
        log.warning("JobScheduler.%s not found; scheduler timers left as they are", _METHOD)
        return False
    if getattr(original, "coalesced", False):
        return True

    def schedule_reevaluation(self, delay: float) -> None:
        lock = self.__dict__.setdefault("_reevaluation_lock", threading.Lock())
        with lock:
            pending = self.__dict__.get("_reevaluation_due")
            due = time.monotonic() + delay
            if pending is not None and pending <= due:
                return
            self._reevaluation_due = due

        def fire() -> None:
            with lock:
                self._reevaluation_due = None
            self._open_jobs.release()

        timer = threading.Timer(delay, fire)
        timer.daemon = True
        timer.start()

    schedule_reevaluation.coalesced = True
    setattr(JobScheduler, _METHOD, schedule_reevaluation)
    return True
