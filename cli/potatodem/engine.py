"""The LIGGGHTS driver: render a deck, run the binary, parse what it wrote.

Nothing else in potatodem touches a LIGGGHTS file format or starts the binary.

Length: one module holds everything that touches the LIGGGHTS binary and its files
(finding it, its version, one-off runs, sessions that serve many runs, the log and dump
readers), so that nothing else starts it or parses what it writes.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import ctypes.util
import functools
import math
import os
import re
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import jinja2
import jinja2.meta
import numpy as np
import pandas as pd

from potatodem.errors import DeckValueError, EngineError
from potatodem.resources import templates_dir

INSTALL_HINT = (
    "LIGGGHTS is not installed or not on PATH: install it with "
    "'sudo apt-get install liggghts' (or 'make setup'), or set POTATODEM_LIGGGHTS"
)
# Warnings LIGGGHTS prints on every multisphere run and that say nothing about this run.
HARMLESS_WARNINGS = (
    "Energy calculated for multisphere particles is currently not correct",
    "Using 'neigh_modify every 1 delay 0 check yes' setting during minimization",
    # the decks give each template its mass and inertia: the tries only weigh the spheres'
    # volumes for CFD coupling (potatodem.shapes.clump.TEMPLATE_TRIES)
    "fix particletemplate/multisphere: ntry is very low",
)
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+\-]*(/[A-Za-z0-9_][A-Za-z0-9_.+\-]*)*$")


# --------------------------------------------------------------------------- render
def deck_value(value) -> str:
    """Format one value for a deck; anything that could carry a command is refused.

    Numbers must be finite; strings must be safe names or relative paths (letters,
    digits, ``_ . + -`` and ``/`` between segments): no whitespace, newline, ``$``,
    ``#``, ``&``, quote or ``..``, so no dataset text can add a LIGGGHTS command.
    Lists render as space-separated values.
    """
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            raise DeckValueError(f"refusing to write a non-finite number ({value}) into a deck")
        return repr(float(value))
    if isinstance(value, str):
        if not _SAFE_NAME.fullmatch(value):
            raise DeckValueError(
                f"refusing to write {value!r} into a deck: only letters, digits, '_.+-' "
                "and relative paths are allowed"
            )
        return value
    if isinstance(value, (list, tuple, np.ndarray)):
        return " ".join(deck_value(v) for v in value)
    raise DeckValueError(f"refusing to write a {type(value).__name__} into a deck")


@functools.lru_cache(maxsize=4)
def _environment(search_path: str) -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(search_path),
        undefined=jinja2.StrictUndefined,
        # an undefined value must raise its own (named) error, not a formatting one
        finalize=lambda v: str(v) if isinstance(v, jinja2.Undefined) else deck_value(v),
        autoescape=False,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render(template: str, context: dict, search_path: Path | None = None) -> str:
    """Render ``template`` (a name under ``templates/``) with ``context``.

    An undefined variable is an error, and every substituted value passes ``deck_value``.
    """
    env = _environment(str(search_path or templates_dir()))
    try:
        return env.get_template(template).render(**context)
    except jinja2.UndefinedError as exc:
        raise DeckValueError(f"deck template {template}: {exc.message}") from None
    except jinja2.TemplateNotFound as exc:
        raise EngineError(
            f"deck template {exc.name} not found in {env.loader.searchpath}"
        ) from None


def template_source(template: str, search_path: Path | None = None) -> str:
    """Text of a template and every partial it includes (for hashing a run)."""
    env = _environment(str(search_path or templates_dir()))
    seen: dict[str, str] = {}

    def visit(name: str) -> None:
        if name in seen:
            return
        source, _, _ = env.loader.get_source(env, name)
        seen[name] = source
        for ref in jinja2.meta.find_referenced_templates(env.parse(source)):
            if ref:
                visit(ref)

    visit(template)
    return "\n".join(f"== {k}\n{v}" for k, v in sorted(seen.items()))


# --------------------------------------------------------------------------- run
_PR_SET_PDEATHSIG = 1  # prctl option (linux/prctl.h)
try:
    _LIBC = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
except OSError:  # pragma: no cover - no C library to ask
    _LIBC = None


def _die_with_parent() -> None:
    """In the child before exec: SIGKILL it when its parent dies (Linux), so a campaign
    killed with ``kill -9`` leaves no LIGGGHTS writing into a run directory being redone."""
    if _LIBC is not None and hasattr(_LIBC, "prctl"):
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


@dataclass
class EngineRun:
    run_dir: Path
    returncode: int
    wall_time_s: float
    loop_time_s: float
    warnings: list[str] = field(default_factory=list)
    log_text: str = ""
    lost_atoms: int = 0


# Open MPI, asked for nothing, starts a singleton LIGGGHTS in about 0.45 s (it forks a
# daemon and probes every transport); one process on one core needs none of it: 0.08 s.
# A variable the user has set wins.
SINGLE_PROCESS_MPI = {
    "OMPI_MCA_ess_singleton_isolated": "1",
    "OMPI_MCA_pml": "ob1",
    "OMPI_MCA_btl": "self",
}


def child_environment() -> dict[str, str]:
    """The environment of a LIGGGHTS process: this one's, with a quick single-process MPI."""
    env = dict(os.environ)
    for name, value in SINGLE_PROCESS_MPI.items():
        env.setdefault(name, value)
    return env


def executable() -> str:
    path = shutil.which(os.environ.get("POTATODEM_LIGGGHTS", "liggghts"))
    if path is None:
        raise EngineError(INSTALL_HINT)
    return path


@functools.lru_cache(maxsize=1)
def version() -> str:
    """LIGGGHTS's own version line, e.g. ``LIGGGHTS-PUBLIC 3.8.0``.

    Every run's hash contains it, so an answer without a version is never hashed: the
    question is asked again (a process starved of CPU or MPI can come back with nothing)
    and, failing three times, the error says what LIGGGHTS printed.
    """
    out = err = ""
    for _ in range(3):
        with tempfile.TemporaryDirectory(prefix="potatodem-version-") as scratch:
            try:
                done = subprocess.run(
                    [executable(), "-log", "none", "-h"],
                    env=child_environment(),
                    capture_output=True,
                    text=True,
                    stdin=subprocess.DEVNULL,
                    timeout=60,
                    cwd=scratch,
                )
            except subprocess.TimeoutExpired:
                out, err = "", "no answer within 60 s"
                continue
        out, err = done.stdout, done.stderr
        match = re.search(r"\(Version ([^,\)]+)", out)
        if match:
            return match.group(1).strip()
    said = (out.strip() or err.strip() or "nothing").splitlines()[0]
    raise EngineError(f"{executable()} -h did not say its version (it printed: {said})")


def run(
    deck_text: str,
    run_dir: Path,
    inputs: dict[str, str] | None = None,
    timeout_s: float = 3600.0,
    stop_marker: str | None = None,
    reuse: int = 1,
) -> EngineRun:
    """Write ``deck_text`` and ``inputs`` into ``run_dir`` and run LIGGGHTS there.

    Output is line-buffered (``stdbuf -oL``) so LIGGGHTS's ``ERROR`` line survives an MPI
    abort; the log is kept as ``log.liggghts`` and the screen as ``screen.txt``.
    ``stop_marker``: a line the deck prints before a deliberate ``quit`` (which exits
    with status 1); with it in the log the run counts as a success.
    ``reuse``: runs one LIGGGHTS process of this thread may serve, one after the other
    (a :class:`Session`); 1 starts a process for this run alone.
    """
    binary = executable()
    run_dir.mkdir(parents=True, exist_ok=True)
    for name, text in (inputs or {}).items():
        (run_dir / name).write_text(text)
    (run_dir / "in.deck").write_text(deck_text)
    if reuse > 1 and batchable(run_dir, stop_marker):
        for attempt in range(STARTUP_TRIES):
            try:
                return _session(reuse).run(run_dir, deck_text, timeout_s)
            except NeverStarted:
                if attempt == STARTUP_TRIES - 1:
                    raise
                time.sleep(0.2 * (attempt + 1))  # a new session reads the deck again
    command = [binary, "-in", "in.deck", "-log", "log.liggghts", "-echo", "log"]
    stdbuf = shutil.which("stdbuf")
    if stdbuf:
        command = [stdbuf, "-oL", *command]
    start = time.perf_counter()
    timed_out = threading.Event()

    def kill_on_timeout(proc: subprocess.Popen) -> None:
        timed_out.set()
        os.killpg(proc.pid, signal.SIGKILL)

    for attempt in range(STARTUP_TRIES):
        with open(run_dir / "screen.txt", "w") as screen:
            proc = subprocess.Popen(
                command,
                cwd=run_dir,
                env=child_environment(),
                stdout=screen,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                preexec_fn=_die_with_parent if os.name == "posix" else None,
            )
            # a blocking wait (Popen.wait with a timeout polls and adds up to 50 ms per run)
            timer = threading.Timer(timeout_s, kill_on_timeout, args=(proc,))
            timer.start()
            try:
                returncode = proc.wait()
            except BaseException:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                raise
            finally:
                timer.cancel()
        if timed_out.is_set():
            raise EngineError(
                f"LIGGGHTS did not finish within {timeout_s:g} s (run directory {run_dir})"
            )
        if returncode == 0 or _started(run_dir) or attempt == STARTUP_TRIES - 1:
            break
        time.sleep(0.2 * (attempt + 1))  # it never read the deck: start it again
    wall = time.perf_counter() - start
    return _finished(run_dir, returncode, wall, stop_marker)


# --------------------------------------------------------------------------- sessions
SESSION_MARK = "potatodem-session"  # the marker lines a session prints around each run
_VARIABLE = re.compile(r"^\s*variable\s+([A-Za-z_][A-Za-z0-9_]*)\s+(\S+)", re.MULTILINE)
_SESSION_PATH = re.compile(r"^/[A-Za-z0-9_.+\-/]*$")


def batchable(run_dir: Path, stop_marker: str | None = None) -> bool:
    """Whether a run can share a LIGGGHTS process: no deliberate ``quit`` (it would end the
    process) and a directory the process can be sent to without quoting."""
    return stop_marker is None and bool(_SESSION_PATH.fullmatch(str(Path(run_dir).resolve())))


class NeverStarted(EngineError):
    """A session's LIGGGHTS process ended before it read its first deck."""


class Session:
    """One LIGGGHTS process that runs decks one after the other, read from its stdin.

    Each run is sent as: ``clear`` (after the first), ``shell cd`` into its directory, its
    own ``log``, ``include in.deck``, ``log none``, then ``variable ... delete`` for every
    variable the deck defined (``clear`` keeps variables, and an ``index`` variable once
    defined ignores a new definition). Marker lines printed around the run give its screen
    (``screen.txt``) and its span. LIGGGHTS ends at an ERROR: that run fails with it and
    the session is over; the next run starts another. A run past its time-out is killed
    with the process.
    """

    def __init__(self):
        command = [executable(), "-log", "none", "-echo", "log"]
        stdbuf = shutil.which("stdbuf")
        if stdbuf:
            command = [stdbuf, "-oL", *command]
        self.proc = subprocess.Popen(
            command,
            env=child_environment(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_die_with_parent if os.name == "posix" else None,
            text=True,
            errors="replace",
            bufsize=1,
        )
        self.runs = 0
        self.alive = True

    def run(self, run_dir: Path, deck_text: str, timeout_s: float) -> EngineRun:
        run_dir = Path(run_dir).resolve()
        n = self.runs
        self.runs += 1
        lines = ["clear"] if n else []
        lines += [
            f"shell cd {run_dir}",
            f'print "{SESSION_MARK} start {n}"',
            "log log.liggghts",
            "include in.deck",
            "log none",
            f'print "{SESSION_MARK} end {n}"',
        ]
        names = dict.fromkeys(m.group(1) for m in _VARIABLE.finditer(deck_text))
        lines += [f"variable {name} delete" for name in names]
        timed_out = threading.Event()

        def kill_on_timeout() -> None:
            timed_out.set()
            self.kill()

        start = time.perf_counter()
        timer = threading.Timer(timeout_s, kill_on_timeout)
        timer.start()
        ended = started = False  # a process already dead breaks the pipe before either
        try:
            self.proc.stdin.write("\n".join(lines) + "\n")
            self.proc.stdin.flush()
            with open(run_dir / "screen.txt", "w") as screen:
                for line in self.proc.stdout:
                    if line.startswith(SESSION_MARK):
                        if line.split()[1] == "end":
                            ended = True
                            break
                        started = True
                    elif started:
                        screen.write(line)
        except BrokenPipeError:  # the process had ended
            pass
        except BaseException:
            self.kill()
            raise
        finally:
            timer.cancel()
        wall = time.perf_counter() - start
        if timed_out.is_set():
            raise EngineError(
                f"LIGGGHTS did not finish within {timeout_s:g} s (run directory {run_dir})"
            )
        if not ended:  # LIGGGHTS stopped inside this run
            self.alive = False
            returncode = self.proc.wait()
            if n == 0 and not started and not _started(run_dir):
                raise NeverStarted(
                    f"LIGGGHTS ended before reading a deck (run directory {run_dir})"
                )
            _finished(run_dir, returncode or 1, wall)  # raises with its ERROR line
            raise EngineError(f"LIGGGHTS stopped (run directory {run_dir})")
        return _finished(run_dir, 0, wall)

    def kill(self) -> None:
        self.alive = False
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait()

    def close(self) -> None:
        """End the process: its stdin closed, LIGGGHTS exits."""
        if self.alive:
            self.alive = False
            with contextlib.suppress(OSError):
                self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()


_SESSIONS = threading.local()
_ALL_SESSIONS: list[Session] = []  # closed when this process exits
_ALL_LOCK = threading.Lock()


def _session(reuse: int) -> Session:
    """This thread's session, a new one once it has served ``reuse`` runs or died.

    Sessions whose process has ended (their thread's exit kills them: ``PDEATHSIG``) are
    reaped and forgotten here."""
    session = getattr(_SESSIONS, "current", None)
    if session is None or not session.alive or session.runs >= reuse:
        with _ALL_LOCK:
            for old in [s for s in _ALL_SESSIONS if s is session or s.proc.poll() is not None]:
                old.close()
                _ALL_SESSIONS.remove(old)
            session = Session()
            _ALL_SESSIONS.append(session)
        _SESSIONS.current = session
    return session


@atexit.register
def close_sessions() -> None:
    """End every session's process (also called when a command's campaign is over)."""
    with _ALL_LOCK:
        for session in list(_ALL_SESSIONS):
            session.close()
        _ALL_SESSIONS.clear()
    _SESSIONS.__dict__.clear()


# A process that exits before LIGGGHTS has logged a line of the deck, and without an ERROR
# line of its own, never read the deck (MPI's start can fail on a starved machine, with
# nothing in the log): it is started again, this often.
STARTUP_TRIES = 3


def _started(run_dir: Path) -> bool:
    """Whether LIGGGHTS read the deck in ``run_dir``: its log has a line, or its screen an
    ERROR line (a deck error can abort before the log is written out)."""
    log = run_dir / "log.liggghts"
    if log.exists() and log.read_text(errors="replace").strip():
        return True
    screen = run_dir / "screen.txt"
    text = screen.read_text(errors="replace") if screen.exists() else ""
    return any(line.lstrip().startswith("ERROR") for line in text.splitlines())


def _finished(
    run_dir: Path, returncode: int, wall: float, stop_marker: str | None = None
) -> EngineRun:
    """The outcome of a run from its log and screen: an ERROR line, or a non-zero exit
    without the ``stop_marker`` of a deliberate ``quit``, fails it."""
    log_path = run_dir / "log.liggghts"
    log_text = log_path.read_text(errors="replace") if log_path.exists() else ""
    screen_path = run_dir / "screen.txt"
    screen_text = screen_path.read_text(errors="replace") if screen_path.exists() else ""
    errors = [
        ln.strip()
        for ln in (screen_text + "\n" + log_text).splitlines()
        if ln.lstrip().startswith("ERROR")
    ]
    stopped = stop_marker is not None and stop_marker in log_text
    if errors or (returncode != 0 and not stopped):
        reason = errors[0] if errors else f"exit status {returncode}, no ERROR line"
        raise EngineError(f"LIGGGHTS failed: {reason} (run directory {run_dir})")
    return EngineRun(
        run_dir=run_dir,
        returncode=returncode,
        wall_time_s=wall,
        loop_time_s=loop_time(log_text),
        warnings=important_warnings(log_text),
        log_text=log_text,
        lost_atoms=lost_atoms(log_text),
    )


def loop_time(log_text: str) -> float:
    """Sum of LIGGGHTS's ``Loop time of X`` over every ``run`` in the log, seconds."""
    return sum(float(m) for m in re.findall(r"Loop time of ([0-9.eE+-]+)", log_text))


def thermo_atoms(log_text: str) -> list[int]:
    """The ``Atoms`` column of every thermo table in the log, in order (all runs).

    A table runs from its ``Step ... Atoms`` header to ``Loop time``; the ``INFO`` lines
    LIGGGHTS prints between its rows are skipped."""
    counts: list[int] = []
    column, width = None, 0
    for line in log_text.splitlines():
        words = line.split()
        if "Step" in words and "Atoms" in words:
            column, width = words.index("Atoms"), len(words)
        elif line.startswith("Loop time"):
            column = None
        elif column is not None and len(words) == width:
            try:
                row = [float(w) for w in words]
            except ValueError:
                continue
            counts.append(int(row[column]))
    return counts


def lost_atoms(log_text: str) -> int:
    """Atoms (spheres) that left the domain: the sum of the drops of the thermo ``Atoms``
    column (decks use ``thermo_modify lost ignore``, so LIGGGHTS itself does not stop).
    A loss and an insertion between two thermo lines cancel; print thermo often enough."""
    counts = thermo_atoms(log_text)
    return sum(max(0, a - b) for a, b in zip(counts, counts[1:], strict=False))


def important_warnings(log_text: str) -> list[str]:
    """Distinct WARNING lines worth showing (lost atoms, time step, mesh), in order."""
    found: list[str] = []
    for line in log_text.splitlines():
        line = line.strip()
        if line.startswith("WARNING") and not any(h in line for h in HARMLESS_WARNINGS):
            if line not in found:
                found.append(line)
    return found


# --------------------------------------------------------------------------- parse
def _numeric_frame(rows: list[list[str]], columns: list[str]) -> pd.DataFrame:
    values = np.array(rows, dtype=float).reshape(len(rows), len(columns))
    return pd.DataFrame(values, columns=columns)


def parse_dump_custom(path: Path) -> pd.DataFrame:
    """All frames of a ``dump custom`` file as one table with a ``step`` column."""
    frames = []
    lines = Path(path).read_text().splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            header = lines[i + 8]
            if not header.startswith("ITEM: ATOMS"):
                raise EngineError(f"{path}: unexpected dump layout near line {i + 9}")
            columns = header.split()[2:]
            rows = [ln.split() for ln in lines[i + 9 : i + 9 + n]]
            frame = _numeric_frame(rows, columns)
            frame.insert(0, "step", step)
            frames.append(frame)
            i += 9 + n
        else:
            i += 1
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True)


def parse_dump_local(path: Path) -> pd.DataFrame:
    """All frames of a ``dump local`` file (``ITEM: ENTRIES ...``) with a ``step`` column."""
    frames = []
    lines = Path(path).read_text().splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            j = i + 4
            while not lines[j].startswith("ITEM: ENTRIES"):
                j += 1
            columns = lines[j].split()[2:]
            rows = [ln.split() for ln in lines[j + 1 : j + 1 + n]]
            frame = _numeric_frame(rows, columns)
            frame.insert(0, "step", step)
            frames.append(frame)
            i = j + 1 + n
        else:
            i += 1
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True)


def parse_print(path: Path) -> pd.DataFrame:
    """A ``fix print`` file whose first (``title``) line names the columns."""
    with open(path) as fh:
        title = fh.readline().lstrip("#").split()
    table = pd.read_csv(path, sep=r"\s+", comment="#", header=None, names=title, skiprows=1)
    return table.apply(pd.to_numeric)


def parse_ave_time(path: Path) -> pd.DataFrame:
    """A scalar/vector ``fix ave/time`` file: the second comment line names the columns."""
    with open(path) as fh:
        comments = [fh.readline() for _ in range(2)]
    names = comments[1].lstrip("#").split()
    table = pd.read_csv(path, sep=r"\s+", comment="#", header=None, names=names)
    return table.apply(pd.to_numeric)
