"""A throw-away single-node SLURM cluster (Debian's slurmctld + slurmd + munge) for tests.

State, spool, logs and a private munged socket live in one directory, on free TCP
ports. The one file outside it is /etc/slurm/slurm.conf (written at start, removed
at stop; start refuses to overwrite one it did not write): the slurm-jobstep
executor plugin (0.6.1) strips every SLURM_* variable, SLURM_CONF included, from
the environment of the ``srun`` it runs inside each job, so a config named by
SLURM_CONF alone is not found there ("Could not establish a configuration source").

The daemons run in the foreground as children of this process, so their PIDs are
known and they are stopped by PID (slurmd, then slurmctld, then munged).

Usage by hand (root; the directory is created and must not exist yet)::

    python tests/system/slurm/cluster.py start /tmp/slurm
    python tests/system/slurm/cluster.py stop /tmp/slurm
"""

from __future__ import annotations

import json
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PACKAGES = ("slurmctld", "slurmd", "slurm-client", "munge")
BINARIES = ("slurmctld", "slurmd", "sbatch", "squeue", "sinfo", "scontrol", "munged")
MEMORY_MARGIN_MB = 2048  # left to the OS and to the Snakemake process that submits
STOP_GRACE_S = 5.0
CONF = Path("/etc/slurm/slurm.conf")
MARKER = "Single-node test cluster written by tests/system/slurm/cluster.py"


class SlurmUnavailable(RuntimeError):
    """SLURM is not installed and cannot be installed here (no apt-get, not root)."""


def missing_binaries() -> list[str]:
    return [b for b in BINARIES if shutil.which(b, path=_sbin_path()) is None]


def _sbin_path() -> str:
    return os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])


def ensure_installed() -> None:
    """Install the Debian packages if a binary is missing; SlurmUnavailable if apt can't."""
    if not missing_binaries():
        return
    if shutil.which("apt-get") is None or os.geteuid() != 0:
        raise SlurmUnavailable(
            f"SLURM binaries missing ({', '.join(missing_binaries())}) and apt-get is not "
            "usable here (needs apt-get and root)"
        )
    env = os.environ | {"DEBIAN_FRONTEND": "noninteractive"}
    for cmd in (["apt-get", "update", "-q"], ["apt-get", "install", "-y", "-q", *PACKAGES]):
        done = subprocess.run(
            cmd, check=False, env=env, capture_output=True, text=True, timeout=600
        )
        if done.returncode != 0:
            raise RuntimeError(
                f"{' '.join(cmd)} failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}"
            )
    if missing_binaries():
        raise RuntimeError(f"still missing after apt-get install: {', '.join(missing_binaries())}")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("", 0))
        return s.getsockname()[1]


def _memory_mb() -> int:
    with open("/proc/meminfo") as f:
        total_kb = next(int(line.split()[1]) for line in f if line.startswith("MemTotal:"))
    return total_kb // 1024 - MEMORY_MARGIN_MB


def _binary(name: str) -> str:
    return shutil.which(name, path=_sbin_path())


class LocalSlurm:
    """Start with :meth:`start`, stop with :meth:`stop` (safe to call on a half-started one)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.host = socket.gethostname().split(".")[0]
        self.conf = CONF
        self.cpus = os.cpu_count() or 1
        self.memory_mb = _memory_mb()
        self.partition = "debug"
        self.processes: dict[str, subprocess.Popen] = {}
        self.munge_dir: Path | None = None

    def start(self, timeout_s: float = 60.0) -> None:
        if self.conf.exists() and MARKER not in self.conf.read_text():
            raise RuntimeError(
                f"{self.conf} exists and was not written by this helper; not replacing it"
            )
        self.root.mkdir(parents=True, exist_ok=False)
        for sub in ("state", "spool", "log"):
            (self.root / sub).mkdir()
        try:
            self._start_munge(timeout_s)
            self._write_conf()
            self._spawn("slurmctld", [_binary("slurmctld"), "-D", "-f", str(self.conf)])
            self._wait_for(["scontrol", "ping"], lambda out: "UP" in out, timeout_s, "slurmctld")
            self._spawn("slurmd", [_binary("slurmd"), "-D", "-f", str(self.conf)])
            self._wait_for(
                ["sinfo", "--noheader", "--Node", "--format=%T"],
                lambda out: out.strip() == "idle",
                timeout_s,
                "node to become idle",
            )
        except BaseException:
            self.stop()
            raise
        self._write_pids()

    def stop(self) -> None:
        # slurmd first: without a controller it ignores SIGTERM (hence the SIGKILL fallback).
        for name in ("slurmd", "slurmctld", "munged"):
            process = self.processes.pop(name, None)
            if process is None:
                continue
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(STOP_GRACE_S)
        if self.munge_dir is not None:
            shutil.rmtree(self.munge_dir, ignore_errors=True)
            self.munge_dir = None
        _remove_conf()
        (self.root / "pids.json").unlink(missing_ok=True)

    def _start_munge(self, timeout_s: float) -> None:
        # munged insists on a socket directory owned by its user, searchable by all and
        # writable by no one else: its own directory under /tmp (pytest's tmp_path is
        # root-only, so munged could not reach a socket there).
        munge = pwd.getpwnam("munge")
        self.munge_dir = Path(tempfile.mkdtemp(prefix="specdenoise-munge-"))
        self.munge_dir.chmod(0o711)
        os.chown(self.munge_dir, munge.pw_uid, munge.pw_gid)
        self.munge_socket = self.munge_dir / "munge.socket"
        self._spawn(
            "munged",
            [
                _binary("munged"),
                "--foreground",
                f"--socket={self.munge_socket}",
                f"--pid-file={self.munge_dir / 'munged.pid'}",
                f"--log-file={self.munge_dir / 'munged.log'}",
                f"--seed-file={self.munge_dir / 'munged.seed'}",
            ],
            user=munge.pw_uid,
            group=munge.pw_gid,
        )
        self._wait_for(
            ["munge", f"--socket={self.munge_socket}", "--no-input"],
            lambda out: out.startswith("MUNGE:"),
            timeout_s,
            "munged",
        )

    def _write_conf(self) -> None:
        r = self.root
        self.conf.parent.mkdir(parents=True, exist_ok=True)
        self.conf.write_text(
            f"""# {MARKER} (state in {r})
ClusterName=specdenoise-test
SlurmctldHost={self.host}
SlurmctldPort={_free_port()}
SlurmdPort={_free_port()}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={self.munge_socket}
StateSaveLocation={r}/state
SlurmdSpoolDir={r}/spool
SlurmctldPidFile={r}/slurmctld.pid
SlurmdPidFile={r}/slurmd.pid
SlurmctldLogFile={r}/log/slurmctld.log
SlurmdLogFile={r}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
# Finished jobs stay visible to squeue this long: the executor's squeue status
# check needs MinJobAge >= 3 x its initial status delay; the tests also ask scontrol
# about every job of a whole smoke run at its end, so keep them for 30 minutes.
MinJobAge=1800
ReturnToService=2
MpiDefault=none
NodeName={self.host} CPUs={self.cpus} RealMemory={self.memory_mb} State=UNKNOWN
PartitionName={self.partition} Nodes={self.host} Default=YES MaxTime=INFINITE State=UP
"""
        )

    def _spawn(self, name: str, cmd: list[str], **kwargs) -> None:
        with open(self.root / "log" / f"{name}.out", "w") as log:
            self.processes[name] = subprocess.Popen(
                cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, **kwargs
            )

    def _wait_for(self, cmd, ready, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        out = ""
        while time.monotonic() < deadline:
            for name, process in self.processes.items():
                if process.poll() is not None:
                    raise RuntimeError(
                        f"{name} exited with {process.returncode}; {self._log_tail()}"
                    )
            done = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=30)
            out = done.stdout + done.stderr
            if done.returncode == 0 and ready(done.stdout):
                return
            time.sleep(0.5)
        raise RuntimeError(
            f"timed out after {timeout_s} s waiting for {what}: {out!r}; {self._log_tail()}"
        )

    def _log_tail(self) -> str:
        tails = []
        for log in sorted((self.root / "log").glob("*")):
            tails.append(f"--- {log.name}\n" + log.read_text(errors="replace")[-1500:])
        return "daemon logs:\n" + "\n".join(tails)

    def _write_pids(self) -> None:
        pids = {name: p.pid for name, p in self.processes.items()}
        pids["munge_dir"] = str(self.munge_dir)
        (self.root / "pids.json").write_text(json.dumps(pids))


def _stop_by_pidfile(root: Path) -> None:
    """`stop` from another process: signal the PIDs that `start` recorded."""
    pids = json.loads((root / "pids.json").read_text())
    for name in ("slurmd", "slurmctld", "munged"):
        pid = pids[name]
        try:
            os.kill(pid, signal.SIGTERM)
            deadline = time.monotonic() + STOP_GRACE_S
            while time.monotonic() < deadline:
                os.kill(pid, 0)
                time.sleep(0.2)
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    shutil.rmtree(pids["munge_dir"], ignore_errors=True)
    _remove_conf()
    (root / "pids.json").unlink()


def _remove_conf() -> None:
    if CONF.exists() and MARKER in CONF.read_text():
        CONF.unlink()


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("start", "stop"):
        print(__doc__, file=sys.stderr)
        return 2
    action, root = argv[0], Path(argv[1])
    if action == "stop":
        _stop_by_pidfile(root)
        return 0
    ensure_installed()
    cluster = LocalSlurm(root)
    cluster.start()
    print(f"single-node SLURM up: {cluster.conf}, state in {root}")
    # The daemons are our children: detach so they outlive this command.
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
