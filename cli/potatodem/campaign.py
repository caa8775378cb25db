"""Runs and campaigns: content-hashed run directories, atomic results, resume.

A run directory is named by the hash of everything that determines the run: the deck
as rendered (template text and parameters), the input files, the LIGGGHTS version and
the name/version of the code that extracts its observables. ``result.json`` is written
last and atomically; a run is done if and only if it exists. A half-finished directory
(killed run) is wiped and redone. Two processes asking for the same run serialise on
a lock file: one computes, the other then reuses. A run that fails (LIGGGHTS error,
timeout, unreadable outputs, too many lost atoms) leaves ``error.json`` and no result,
so the next campaign tries it again.

:func:`execute` runs a batch of specs on the executor in force (see
:mod:`potatodem.executor`): every run is tried, failures are collected, and a
:class:`CampaignError` naming each failed run is raised once the batch is over.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from potatodem import __version__, engine, executor
from potatodem.errors import EngineError, PotatodemError, _one_line
from potatodem.executor import default_workers  # noqa: F401 (the campaign's public name)
from potatodem.progress import BatchProgress, batch_title, stderr_console

RESULT = "result.json"
ERROR = "error.json"  # a failed run: its message; never counts as done
STARTED = "run.json"  # written when a run starts: label, parameters, host, process
LOCK_SUFFIX = ".lock"


def write_json_atomic(path: Path, data) -> None:
    """Write JSON to ``path`` via a temporary file in the same folder, then rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=2, sort_keys=True, default=_json_default)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _json_default(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot store {type(value).__name__} in a result")


@dataclass
class RunSpec:
    """One LIGGGHTS run: a rendered deck, its input files, and how to read its result.

    ``extract(run_dir) -> dict`` turns the run's output files into observables;
    ``extractor`` names that code (bump its version when the extraction changes).
    ``extract`` travels to Dask workers with the spec: make it a module-level function
    (or a ``functools.partial`` of one) so that the spec pickles.
    ``max_lost_atoms``: a run losing more atoms (spheres leaving the domain) fails.
    Neither it nor ``timeout_s`` changes the run's key.
    """

    label: str
    deck: str
    extract: Callable[[Path], dict]
    extractor: str
    inputs: dict[str, str] = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    timeout_s: float = 3600.0
    stop_marker: str | None = None
    max_lost_atoms: int | None = None

    def key(self) -> str:
        digest = hashlib.sha256()
        for part in (engine.version(), self.extractor, self.deck):
            digest.update(part.encode())
            digest.update(b"\0")
        for name in sorted(self.inputs):
            digest.update(name.encode() + b"\0" + self.inputs[name].encode() + b"\0")
        return digest.hexdigest()[:20]


@dataclass
class RunOutcome:
    spec: RunSpec
    run_dir: Path
    result: dict
    reused: bool


@dataclass
class RunFailure:
    spec: RunSpec
    run_dir: Path
    message: str


class CampaignError(PotatodemError):
    """Some runs of a batch failed; the others finished and are kept.

    ``str()`` is a header line and one line per failed run (label, run hash, reason).
    """

    def __init__(self, failures: list[RunFailure], total: int):
        super().__init__(failures, total)
        self.failures = failures
        self.total = total

    def lines(self) -> list[str]:
        return [
            f"  {f.spec.label} ({f.run_dir.name}): {_one_line(f.message)}" for f in self.failures
        ]

    def __str__(self) -> str:
        head = (
            f"{len(self.failures)} of {self.total} runs failed (the others are kept; "
            "running the command again retries only these):"
        )
        return "\n".join([head, *self.lines()])


@contextlib.contextmanager
def exclusive_lock(path: Path, blocking: bool = True) -> Iterator[bool]:
    """Hold an exclusive ``flock`` on ``path`` (created if missing) for the block.

    Yields False (without the lock) when ``blocking`` is off and another process holds it.
    The lock file may be removed by whoever holds it (``runs clean``): a process that
    was waiting then finds its file gone and locks the new one instead.
    """
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            yield False
            return
        except BaseException:
            os.close(fd)
            raise
        try:
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    try:
        yield True
    finally:
        os.close(fd)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


RUN_STATUSES = ("done", "failed", "running", "unfinished")


@dataclass
class RunEntry:
    """One run directory of a store as ``runs list`` shows it."""

    key: str
    status: str  # one of RUN_STATUSES
    label: str
    path: Path
    loop_time_s: float | None
    time_unix: float  # when it was computed, failed or started
    error: str | None = None

    def age_s(self, now: float | None = None) -> float:
        return max(0.0, (now or time.time()) - self.time_unix)


def _is_run_name(name: str) -> bool:
    return len(name) == 20 and all(c in "0123456789abcdef" for c in name)


def _lock_held(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


class RunStore:
    """A folder of run directories, shared by every command that points at it."""

    def __init__(self, root: Path):
        self.root = Path(root)

    def run_dir(self, spec: RunSpec) -> Path:
        return self.root / spec.key()

    def lock_path(self, key: str) -> Path:
        return self.root / f"{key}{LOCK_SUFFIX}"

    def is_done(self, spec: RunSpec) -> bool:
        return (self.run_dir(spec) / RESULT).exists()

    def result(self, spec: RunSpec) -> dict | None:
        """The finished run's result, or None."""
        return _read_json(self.run_dir(spec) / RESULT)

    def run(self, spec: RunSpec, reuse: int = 1) -> RunOutcome:
        """The run's outcome: reused when finished, else computed (``reuse``: runs one
        LIGGGHTS process of this thread may serve, see :func:`potatodem.engine.run`)."""
        run_dir = self.run_dir(spec)
        done = run_dir / RESULT
        if done.exists():
            return RunOutcome(spec, run_dir, json.loads(done.read_text()), reused=True)
        self.root.mkdir(parents=True, exist_ok=True)
        with exclusive_lock(self.lock_path(run_dir.name)):
            if done.exists():  # another process finished it while we waited
                return RunOutcome(spec, run_dir, json.loads(done.read_text()), reused=True)
            if run_dir.exists():  # left over from a killed or failed run
                shutil.rmtree(run_dir)
            started = time.time()
            try:
                result = self._compute(spec, run_dir, started, reuse)
            except PotatodemError as exc:
                self.record_failure(spec, str(exc), started)
                raise
            write_json_atomic(done, result)
        return RunOutcome(spec, run_dir, result, reused=False)

    def _compute(self, spec: RunSpec, run_dir: Path, started: float, reuse: int) -> dict:
        run_dir.mkdir(parents=True)
        write_json_atomic(
            run_dir / STARTED,
            {
                "label": spec.label,
                "parameters": spec.parameters,
                "started_unix": started,
                "host": socket.gethostname(),
                "pid": os.getpid(),
            },
        )
        outcome = engine.run(
            spec.deck, run_dir, spec.inputs, spec.timeout_s, spec.stop_marker, reuse=reuse
        )
        if spec.max_lost_atoms is not None and outcome.lost_atoms > spec.max_lost_atoms:
            raise EngineError(
                f"{outcome.lost_atoms} atoms left the domain (at most {spec.max_lost_atoms} "
                f"allowed) in run {spec.label}; run directory {run_dir}"
            )
        try:
            observables = spec.extract(run_dir)
        except EngineError:
            raise
        except Exception as exc:  # a deck that ran but wrote nothing usable
            raise EngineError(
                f"could not read the results of run {spec.label} ({exc}); run directory {run_dir}"
            ) from exc
        return {
            "label": spec.label,
            "parameters": spec.parameters,
            "observables": observables,
            "engine": {
                "liggghts_version": engine.version(),
                "loop_time_s": outcome.loop_time_s,
                "wall_time_s": outcome.wall_time_s,
                "warnings": outcome.warnings,
                "lost_atoms": outcome.lost_atoms,
            },
            "potatodem_version": __version__,
            "extractor": spec.extractor,
            "started_unix": started,
            "host": socket.gethostname(),
            "pid": os.getpid(),
        }

    def record_failure(self, spec: RunSpec, message: str, started: float | None = None) -> None:
        """Leave ``error.json`` in the run's directory (which then holds no result)."""
        write_json_atomic(
            self.run_dir(spec) / ERROR,
            {
                "label": spec.label,
                "parameters": spec.parameters,
                "error": message,
                "started_unix": started,
                "failed_unix": time.time(),
                "host": socket.gethostname(),
                "potatodem_version": __version__,
            },
        )

    def entry(self, key: str) -> RunEntry:
        path = self.root / key
        result = _read_json(path / RESULT)
        started = _read_json(path / STARTED) or {}
        if result is not None:
            return RunEntry(
                key,
                "done",
                result.get("label", ""),
                path,
                result.get("engine", {}).get("loop_time_s"),
                result.get("started_unix") or path.stat().st_mtime,
            )
        error = _read_json(path / ERROR)
        status = (
            "running" if _lock_held(self.lock_path(key)) else "failed" if error else "unfinished"
        )
        info = error or started
        when = (error or {}).get("failed_unix") or started.get("started_unix")
        return RunEntry(
            key,
            status,
            info.get("label", ""),
            path,
            None,
            when or path.stat().st_mtime,
            error=(error or {}).get("error"),
        )

    def entries(self) -> list[RunEntry]:
        """Every run directory, oldest first."""
        if not self.root.is_dir():
            return []
        found = []
        for path in self.root.iterdir():
            if path.is_dir() and _is_run_name(path.name):
                try:
                    found.append(self.entry(path.name))
                except FileNotFoundError:  # removed while listing
                    continue
        return sorted(found, key=lambda e: (e.time_unix, e.key))

    def find(self, prefix: str) -> RunEntry:
        """The run whose hash starts with ``prefix`` (at least 4 characters)."""
        prefix = prefix.strip().lower()
        if len(prefix) < 4:
            raise PotatodemError("give at least 4 characters of the run's hash")
        matches = (
            sorted(p.name for p in self.root.iterdir() if p.name.startswith(prefix) and p.is_dir())
            if self.root.is_dir()
            else []
        )
        if not matches:
            raise PotatodemError(f"no run {prefix} in the run store {self.root}")
        if len(matches) > 1:
            raise PotatodemError(
                f"{prefix} matches {len(matches)} runs ({', '.join(matches[:4])}, ...): "
                "give more of the hash"
            )
        return self.entry(matches[0])

    def select(self, everything: bool = False, older_than_s: float | None = None) -> list[RunEntry]:
        """What ``runs clean`` removes: failed and unfinished runs; every run with
        ``everything``; with ``older_than_s`` every run computed (or failed, or started)
        longer ago than that. A running run is never selected."""
        now = time.time()
        chosen = []
        for entry in self.entries():
            if entry.status == "running":
                continue
            if older_than_s is not None:
                if entry.age_s(now) > older_than_s:
                    chosen.append(entry)
            elif everything or entry.status in ("failed", "unfinished"):
                chosen.append(entry)
        return chosen

    def remove(self, entry: RunEntry) -> bool:
        """Delete a run directory and its lock file, unless a process is running it (or,
        for a run that was not done when listed, has finished it since)."""
        lock = self.lock_path(entry.key)
        with exclusive_lock(lock, blocking=False) as locked:
            if not locked or (entry.status != "done" and (entry.path / RESULT).exists()):
                return False
            shutil.rmtree(entry.path, ignore_errors=True)
            lock.unlink(missing_ok=True)  # a waiting process notices and locks anew
        return True


def _run_task(root: str, spec: RunSpec, key: str, reuse: int = 1) -> dict:
    """One run, where the executor puts it (this process, a thread, a Dask worker).

    Returns the result (``reused`` if another process had finished it) or the error;
    only a bug raises. ``key`` is the run's hash as the campaign computed it: a worker
    with another LIGGGHTS (another hash) refuses instead of filing the run elsewhere.
    """
    store = RunStore(Path(root))
    try:
        if spec.key() != key:
            raise EngineError(
                f"this worker's LIGGGHTS ({engine.version()}) is not the campaign's: run "
                f"{spec.label} would get another hash; give every worker the same LIGGGHTS"
            )
        outcome = store.run(spec, reuse)
    except PotatodemError as exc:
        return {"error": str(exc)}
    return {"result": outcome.result, "reused": outcome.reused}


def execute(
    store: RunStore,
    specs: Iterable[RunSpec],
    workers: int = 1,
    report: Callable[[str], None] | None = None,
) -> list[RunOutcome]:
    """Run every spec (reusing finished ones) and return the outcomes in the order of specs.

    The runs go to the executor in force (:func:`potatodem.executor.configure`, as the
    command line sets it); a caller that configured none gets ``workers`` local threads.
    Finished runs are read here without a task. Every run is tried; if any failed,
    :class:`CampaignError` is raised after the others finished. Without a progress
    display, ``report`` receives one line per run.
    """
    specs = list(specs)
    keys = [spec.key() for spec in specs]
    first: dict[str, int] = {}
    for i, key in enumerate(keys):
        first.setdefault(key, i)
    outcomes: dict[str, RunOutcome] = {}
    pending: list[int] = []
    for key, i in first.items():
        result = store.result(specs[i])
        if result is None:
            pending.append(i)
        else:
            outcomes[key] = RunOutcome(specs[i], store.root / key, result, reused=True)
    failures: list[RunFailure] = []

    with executor.for_batch(workers) as runner:
        backend = runner.backend_for(len(pending))
        progress = BatchProgress(
            batch_title([s.label for s in specs]),
            total=len(pending),
            reused=len(outcomes),
            where=runner.describe(backend),
            console=stderr_console() if runner.config.progress else None,
            report=report,
        )
        for key in outcomes:
            progress.reused_run(outcomes[key].spec.label, key)
        if pending:
            store.root.mkdir(parents=True, exist_ok=True)
        reuse = runner.config.batch
        tasks = [(str(store.root), specs[i], keys[i], reuse) for i in pending]
        try:
            for n, value in runner.map(_run_task, tasks, backend):
                spec, key = specs[pending[n]], keys[pending[n]]
                if isinstance(value, PotatodemError):  # the task itself was lost
                    store.record_failure(spec, str(value))
                    value = {"error": str(value)}
                if "error" in value:
                    failures.append(RunFailure(spec, store.root / key, value["error"]))
                    progress.failed(spec.label, value["error"], key)
                    continue
                outcome = RunOutcome(spec, store.root / key, value["result"], value["reused"])
                outcomes[key] = outcome
                how = (
                    "reused"
                    if outcome.reused
                    else f"ran in {outcome.result['engine']['wall_time_s']:.1f} s"
                )
                progress.ran(spec.label, how, key)
        finally:
            progress.close()
    if failures:
        failures.sort(key=lambda f: first[f.run_dir.name])
        raise CampaignError(failures, total=len(first))
    return [
        outcomes[key]
        if first[key] == i  # the same run asked again below finds it done
        else RunOutcome(spec, outcomes[key].run_dir, outcomes[key].result, reused=True)
        for i, (spec, key) in enumerate(zip(specs, keys, strict=True))
    ]
