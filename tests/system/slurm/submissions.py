"""How many sbatch submissions a run makes: one per group job, one per ungrouped job.

Counted from a dry run (`snakemake -n`) with the SLURM profile; local jobs (the
`all` target and any `localrule`) run in the submitting process and are not counted.

    python tests/system/slurm/submissions.py --configfile config/paper.yaml
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
PROFILE = REPO / "workflow" / "profiles" / "slurm"
LOCAL_TARGET_RULES = {"all"}  # norun target rule: Snakemake runs it in the main process

_GROUP_JOB = re.compile(r"^\[[^\]]*\] Group job (\S+)", re.MULTILINE)
# Jobs of a group are printed indented below the group line; ungrouped ones are not.
_UNGROUPED_JOB = re.compile(r"^rule (\w+):", re.MULTILINE)


def count_submissions(dry_run_output: str) -> Counter:
    """{'group <name>' or rule name: number of submissions} from a dry run's output."""
    counts = Counter(f"group {name}" for name in _GROUP_JOB.findall(dry_run_output))
    counts.update(r for r in _UNGROUPED_JOB.findall(dry_run_output) if r not in LOCAL_TARGET_RULES)
    return counts


def count_jobs(dry_run_output: str) -> Counter:
    """{rule: number of jobs}, grouped or not, from a dry run's output."""
    return Counter(re.findall(r"^(?:    )?(?:local)?rule (\w+):", dry_run_output, re.MULTILINE))


def dry_run(args: list[str], cwd: Path | str = REPO, timeout_s: float = 600) -> str:
    cmd = [
        sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile"),
        "--profile", str(PROFILE), "--dry-run", *args,
    ]  # fmt: skip
    env = os.environ | {"PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    done = subprocess.run(
        cmd, check=False, cwd=cwd, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True,
        timeout=timeout_s,
    )  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(
            f"dry run failed ({' '.join(cmd)}):\n{done.stdout[-3000:]}{done.stderr[-3000:]}"
        )
    return done.stdout + done.stderr


def main(argv: list[str]) -> int:
    counts = count_submissions(dry_run(argv))
    for name, n in sorted(counts.items()):
        print(f"{name:40s} {n:8d}")
    print(f"{'total SLURM submissions':40s} {sum(counts.values()):8d}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
