"""Runs and campaigns: content-hashed run directories, atomic results, resume.

A run directory is named by the hash of everything that determines the run: the deck
as rendered (template text and parameters), the input files, the LIGGGHTS version and
the name/version of the code that extracts its observables. ``result.json`` is written
last and atomically; a run is done if and only if it exists. A half-finished directory
(killed run) is wiped and redone. Two processes asking for the same run serialise on
a lock file: one computes, the other then reuses.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from potatodem import __version__, engine
from potatodem.errors import EngineError

RESULT = "result.json"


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
    """

    label: str
    deck: str
    extract: Callable[[Path], dict]
    extractor: str
    inputs: dict[str, str] = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    timeout_s: float = 3600.0
    stop_marker: str | None = None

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


class RunStore:
    """A folder of run directories, shared by every command that points at it."""

    def __init__(self, root: Path):
        self.root = Path(root)

    def run_dir(self, spec: RunSpec) -> Path:
        return self.root / spec.key()

    def is_done(self, spec: RunSpec) -> bool:
        return (self.run_dir(spec) / RESULT).exists()

    def run(self, spec: RunSpec) -> RunOutcome:
        run_dir = self.run_dir(spec)
        done = run_dir / RESULT
        if done.exists():
            return RunOutcome(spec, run_dir, json.loads(done.read_text()), reused=True)
        self.root.mkdir(parents=True, exist_ok=True)
        with open(self.root / f"{run_dir.name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if done.exists():  # another process finished it while we waited
                return RunOutcome(spec, run_dir, json.loads(done.read_text()), reused=True)
            if run_dir.exists():  # left over from a killed run
                shutil.rmtree(run_dir)
            started = time.time()
            outcome = engine.run(spec.deck, run_dir, spec.inputs, spec.timeout_s, spec.stop_marker)
            try:
                observables = spec.extract(run_dir)
            except EngineError:
                raise
            except Exception as exc:  # a deck that ran but wrote nothing usable
                raise EngineError(
                    f"could not read the results of run {spec.label} ({exc}); "
                    f"run directory {run_dir}"
                ) from exc
            result = {
                "label": spec.label,
                "parameters": spec.parameters,
                "observables": observables,
                "engine": {
                    "liggghts_version": engine.version(),
                    "loop_time_s": outcome.loop_time_s,
                    "wall_time_s": outcome.wall_time_s,
                    "warnings": outcome.warnings,
                },
                "potatodem_version": __version__,
                "extractor": spec.extractor,
                "started_unix": started,
            }
            write_json_atomic(done, result)
        return RunOutcome(spec, run_dir, result, reused=False)


def execute(
    store: RunStore,
    specs: Iterable[RunSpec],
    workers: int = 1,
    report: Callable[[str], None] | None = None,
) -> list[RunOutcome]:
    """Run every spec (reusing finished ones), ``workers`` LIGGGHTS processes at a time.

    Results come back in the order of ``specs``. ``report`` receives one line per run.
    """
    specs = list(specs)

    def one(spec: RunSpec) -> RunOutcome:
        outcome = store.run(spec)
        if report:
            how = (
                "reused"
                if outcome.reused
                else (f"ran in {outcome.result['engine']['wall_time_s']:.1f} s")
            )
            report(f"  {spec.label}: {how} ({outcome.run_dir.name})")
        return outcome

    if workers <= 1 or len(specs) <= 1:
        return [one(s) for s in specs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, specs))


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)
