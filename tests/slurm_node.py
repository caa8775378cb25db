"""A single-node SLURM in a folder: munged, slurmctld and slurmd of Debian's packages.

The tests start one (``tests/test_slurm.py``) and so does ``make slurm`` for a person who
wants to try ``--cluster slurm`` on one machine::

    python tests/slurm_node.py start DIR   # prints the SLURM_CONF to export
    python tests/slurm_node.py stop DIR

Everything lives in ``DIR``: a munge key and socket, ``slurm.conf`` (the node's CPUs and
memory as ``slurmd -C`` reads them from the machine), state, spool and logs. The daemons run
as this user (root: SLURM starts jobs as their owner) on free ports; their PIDs are recorded
in ``DIR/pids.json`` and only those processes are stopped. Partitions: ``debug`` (the
default, jobs of at most four hours), ``agri`` (``AllowAccounts=agri``: with no accounting
database it refuses every account) and ``down`` (takes jobs, starts none). Missing packages
(``slurm-wlm``, ``munge``) are installed with apt-get.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

PACKAGES = ("slurm-wlm", "munge")
PROGRAMS = ("munged", "mungekey", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sinfo")
DAEMONS = ("munged", "slurmctld", "slurmd")
PARTITION_MAX_TIME = "04:00:00"
START_TIMEOUT_S = 60.0


class SlurmSetupError(RuntimeError):
    """SLURM could not be installed or started: says why and where the logs are."""


def missing_programs() -> list[str]:
    return [name for name in PROGRAMS if not _which(name)]


def _which(name: str) -> str | None:
    # munged and the SLURM daemons live in /usr/sbin, not always on a user's PATH
    return shutil.which(name) or shutil.which(name, path="/usr/sbin:/sbin")


def install() -> None:
    """Install Debian's slurm-wlm and munge when a program of theirs is missing (as the
    Makefile installs LIGGGHTS: apt-get install, and on failure apt-get update first)."""
    if not missing_programs():
        return
    sudo = [] if os.geteuid() == 0 else ["sudo"]
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    get = [*sudo, "apt-get", "install", "-y", "--no-install-recommends", *PACKAGES]
    log = []
    for attempt in ([get], [[*sudo, "apt-get", "update"], get]):
        ok = True
        for command in attempt:
            try:
                proc = subprocess.run(
                    command, capture_output=True, text=True, env=env, stdin=subprocess.DEVNULL
                )
            except OSError as exc:
                log.append(f"{' '.join(command)}: {exc}")
                ok = False
                break
            log.append(proc.stdout[-2000:] + proc.stderr[-2000:])
            if proc.returncode != 0:
                ok = False
                break
        if ok and not missing_programs():
            return
    raise SlurmSetupError(
        f"cannot install {' and '.join(PACKAGES)} with apt-get (still missing: "
        f"{', '.join(missing_programs())}); install them by hand or run 'make slurm':\n"
        + "\n".join(log)
    )


def free_ports(n: int) -> list[int]:
    sockets = [socket.socket() for _ in range(n)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


def node_line() -> tuple[str, str]:
    """(node name, ``NodeName=...`` line) of this machine as ``slurmd -C`` reads it."""
    out = subprocess.run(
        [_which("slurmd"), "-C"], capture_output=True, text=True, check=True
    ).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("NodeName="))
    name = line.split()[0].split("=", 1)[1]
    return name, f"{line} NodeAddr=127.0.0.1 State=UNKNOWN"


class SlurmNode:
    """A single-node SLURM under ``root``; :meth:`start`, then :meth:`stop`."""

    def __init__(self, root: Path):
        self.root = Path(root).resolve()
        self.conf = self.root / "slurm.conf"
        self.pids_file = self.root / "pids.json"
        self.pids: dict[str, int] = {}
        self._children: dict[str, subprocess.Popen] = {}

    @property
    def env(self) -> dict[str, str]:
        """What a client (sbatch, squeue, potatodem) needs to talk to this SLURM."""
        return {"SLURM_CONF": str(self.conf)}

    def write_config(self) -> str:
        for sub in ("state", "spool", "munge", "jobs"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        os.chmod(self.root / "munge", 0o711)  # clients reach the socket
        key = self.root / "munge" / "munge.key"
        if not key.exists():
            subprocess.run([_which("mungekey"), "--create", "--keyfile", str(key)], check=True)
        os.chmod(key, 0o600)
        name, node = node_line()
        ctld_port, slurmd_port = free_ports(2)
        r = self.root
        lines = [
            "ClusterName=potatodem",
            f"SlurmctldHost={name}(127.0.0.1)",
            f"SlurmUser={_user()}",
            "AuthType=auth/munge",
            "CredType=cred/munge",
            f"AuthInfo=socket={r / 'munge' / 'munge.socket'}",
            f"SlurmctldPort={ctld_port}",
            f"SlurmdPort={slurmd_port}",
            f"StateSaveLocation={r / 'state'}",
            f"SlurmdSpoolDir={r / 'spool'}",
            f"SlurmctldPidFile={r / 'slurmctld.pid'}",
            f"SlurmdPidFile={r / 'slurmd.pid'}",
            f"SlurmctldLogFile={r / 'slurmctld.log'}",
            f"SlurmdLogFile={r / 'slurmd.log'}",
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_Core_Memory",
            "MpiDefault=none",
            "ReturnToService=2",
            "SchedulerType=sched/builtin",
            "EnforcePartLimits=ALL",
            "AccountingStorageType=accounting_storage/none",
            "MailProg=/bin/true",
            "SwitchType=switch/none",
            "KillWait=2",
            "MinJobAge=10",
            "SlurmdTimeout=30",
            "InactiveLimit=0",
            node,
            f"PartitionName=debug Nodes={name} Default=YES MaxTime={PARTITION_MAX_TIME} State=UP",
            f"PartitionName=agri Nodes={name} AllowAccounts=agri State=UP",
            f"PartitionName=down Nodes={name} State=DOWN",
        ]
        self.conf.write_text("\n".join(lines) + "\n")
        return name

    def start(self, detach: bool = False, timeout_s: float = START_TIMEOUT_S) -> None:
        """Start munged, slurmctld and slurmd; return once the node takes jobs."""
        install()
        name = self.write_config()
        m = self.root / "munge"
        commands = {
            "munged": [
                _which("munged"),
                "--foreground",
                "--force",
                f"--key-file={m / 'munge.key'}",
                f"--socket={m / 'munge.socket'}",
                f"--pid-file={m / 'munged.pid'}",
                f"--log-file={m / 'munged.log'}",
                f"--seed-file={m / 'munged.seed'}",
            ],
            "slurmctld": [_which("slurmctld"), "-D", "-c", "-i", "-f", str(self.conf)],
            "slurmd": [_which("slurmd"), "-D", "-f", str(self.conf), "-N", name],
        }
        deadline = time.monotonic() + timeout_s
        try:
            for daemon in DAEMONS:
                self._spawn(daemon, commands[daemon], detach)
                if daemon == "munged":
                    self._wait(lambda: (m / "munge.socket").exists(), deadline, "munged's socket")
            self._wait(self._node_idle, deadline, f"node {name} idle in sinfo")
        except BaseException:
            self.stop()
            raise

    def _spawn(self, daemon: str, command: list[str], detach: bool) -> None:
        with open(self.root / f"{daemon}.out", "w") as out:
            proc = subprocess.Popen(
                command,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=detach,
            )
        self._children[daemon] = proc
        self.pids[daemon] = proc.pid
        self.pids_file.write_text(json.dumps(self.pids))

    def _wait(self, ready, deadline: float, what: str) -> None:
        while time.monotonic() < deadline:
            for daemon, proc in self._children.items():
                if proc.poll() is not None:
                    raise SlurmSetupError(
                        f"{daemon} exited with code {proc.returncode} while waiting for "
                        f"{what}; logs in {self.root}:\n{self.logs()}"
                    )
            if ready():
                return
            time.sleep(0.1)
        raise SlurmSetupError(f"no {what} within the time; logs in {self.root}:\n{self.logs()}")

    def _node_idle(self) -> bool:
        proc = self.run("sinfo", "-h", "-p", "debug", "-o", "%T", check=False)
        return proc.returncode == 0 and proc.stdout.strip() == "idle"

    def run(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        """A SLURM client command (squeue, scancel, ...) against this node."""
        return subprocess.run(
            [_which(args[0]), *args[1:]],
            capture_output=True,
            text=True,
            env={**os.environ, **self.env},
            check=check,
            timeout=30,
        )

    def jobs(self) -> list[tuple[str, str, str]]:
        """(job id, state, reason) of every job squeue shows."""
        out = self.run("squeue", "-h", "-o", "%i %T %r").stdout
        return [tuple(line.split(None, 2)) for line in out.splitlines() if line.strip()]

    def logs(self, tail: int = 20) -> str:
        found = []
        for path in sorted(self.root.glob("*.out")) + sorted(self.root.rglob("*.log")):
            lines = path.read_text(errors="replace").splitlines()[-tail:]
            found.append(f"--- {path.name}\n" + "\n".join(lines))
        return "\n".join(found)

    def stop(self) -> None:
        """Cancel what is left in the queue, then stop exactly the recorded daemons (slurmd,
        slurmctld, munged), each with SIGTERM and after 10 s SIGKILL."""
        if not self.pids and self.pids_file.exists():
            self.pids = json.loads(self.pids_file.read_text())
        if "slurmctld" in self.pids and _alive(self.pids["slurmctld"]):
            self.run("scancel", "--full", "--user", _user(), check=False)
        for daemon in reversed(DAEMONS):
            pid = self.pids.get(daemon)
            if pid is None or not _alive(pid):
                continue
            os.kill(pid, signal.SIGTERM)
            proc = self._children.get(daemon)
            deadline = time.monotonic() + 10
            while _alive(pid, proc) and time.monotonic() < deadline:
                time.sleep(0.05)
            if _alive(pid, proc):
                os.kill(pid, signal.SIGKILL)
                if proc is not None:
                    proc.wait()
        self.pids.clear()
        self._children.clear()
        self.pids_file.unlink(missing_ok=True)


def _user() -> str:
    import pwd

    return pwd.getpwuid(os.geteuid()).pw_name


def _alive(pid: int, proc: subprocess.Popen | None = None) -> bool:
    if proc is not None:
        return proc.poll() is None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("start", "stop"):
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    node = SlurmNode(Path(argv[1]))
    if argv[0] == "stop":
        node.stop()
        print(f"stopped the SLURM in {node.root}")
        return 0
    try:
        node.start(detach=True)
    except SlurmSetupError as exc:
        print(f"slurm_node: {exc}", file=sys.stderr)
        return 1
    pids = ", ".join(f"{d} {p}" for d, p in node.pids.items())
    print(f"a single-node SLURM runs in {node.root} ({pids}); to use it:")
    print(f"  export SLURM_CONF={node.conf}")
    print("  potatodem calibrate restitution --preset smoke --cluster slurm --workers 2")
    print(f"  squeue   # the jobs; stop it with: make slurm-stop SLURM_DIR={node.root}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
