"""Campaigns at scale: one executor for every multi-run command (threads, a local Dask
cluster, a Dask scheduler, SLURM/PBS), failed runs recorded and retried, kill-safe resume,
concurrent campaigns on one store, and ``potatodem runs``."""

from __future__ import annotations

import json
import os
import pickle
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from campaign_specs import FAILING_DECK, LOSING_DECK, value_spec
from helpers import one_sphere, study_card
from potatodem import engine
from potatodem.campaign import (
    ERROR,
    RESULT,
    CampaignError,
    RunStore,
    exclusive_lock,
    execute,
    write_json_atomic,
)
from potatodem.executor import (
    LOCAL_DASK_MIN_RUNS,
    Executor,
    ExecutorConfig,
    ExecutorError,
    configure,
    jobqueue_cluster,
)
from potatodem.presets import get_preset

TESTS_DIR = Path(__file__).resolve().parent
SMOKE = get_preset("smoke")
# the smoke tuber-steel calibration with 6 sweep points: 9 drop runs of about 0.6 s
SMOKE_CALIBRATION = ("calibrate", "restitution", "--preset", "smoke", "--points", "6", "--json")
# what must not depend on how or where the runs executed
SCIENCE = ("calibrated", "fit", "sweep", "confirmation", "validation", "measured")


def potatodem(*args, env=None, timeout=300, input=None):
    return subprocess.run(
        [sys.executable, "-m", "potatodem", *map(str, args)],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=timeout,
        input=input,
        stdin=None if input is not None else subprocess.DEVNULL,
    )


def finished_runs(runs: Path) -> dict[str, tuple]:
    """Every finished run: (inode, mtime, started_unix) of its result.json."""
    found = {}
    for path in runs.glob(f"*/{RESULT}"):
        stat = path.stat()
        found[path.parent.name] = (
            stat.st_ino,
            stat.st_mtime_ns,
            json.loads(path.read_text())["started_unix"],
        )
    return found


def assert_untouched(before: dict, after: dict) -> None:
    recomputed = [key for key in before if after.get(key) != before[key]]
    assert not recomputed, f"finished runs were redone: {recomputed}"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """The smoke calibration run once, uninterrupted, all local."""
    tmp = tmp_path_factory.mktemp("reference")
    proc = potatodem(*SMOKE_CALIBRATION, "--quiet", "--runs", tmp / "runs", "--out", tmp / "out")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


# --------------------------------------------------------------------------- specs travel


@pytest.fixture
def pinned_version(monkeypatch):
    monkeypatch.setattr(engine, "version", lambda: "LIGGGHTS-PUBLIC 3.8.0")


def every_experiment_spec():
    from potatodem.datasets import load_dataset
    from potatodem.experiments import drop, guide, incline, pile
    from potatodem.shapes import fill_with_spheres, single_cut_normal
    from potatodem.shapes.build import encode_radii
    from potatodem.shapes.clump import Clump
    from potatodem.shapes.mix import ClumpMix, MixEntry

    card = study_card()
    cover = fill_with_spheres(single_cut_normal(0.05, 0.04, 0.028), 10, grid_points=12)
    clump = Clump(
        cover.centres_m, encode_radii(cover.radii_m, cover.faces), cover.faces, cover.solid
    )
    protocol = incline.InclineProtocol.from_dataset(load_dataset("dutch15"))
    shape = guide.GuideGeometry.of(card, 0.5, 0.03, 0.014)
    return {
        "drop": drop.drop_spec(card, one_sphere(0.02), 0.35, SMOKE, "drop"),
        "guide": guide.guide_spec(card, shape, 0.1, SMOKE, "guide"),
        "incline": incline.incline_spec(card, clump, protocol, SMOKE, "incline"),
        "pile": pile.pile_spec(
            card,
            ClumpMix((MixEntry("single_cut_normal", 1.0, 1.0, clump),), 1200.0),
            5,
            SMOKE,
            "pile",
        ),
    }


def test_every_experiment_spec_survives_the_trip_to_a_dask_worker(pinned_version):
    from distributed.protocol import pickle as dask_pickle

    for name, spec in every_experiment_spec().items():
        back = dask_pickle.loads(dask_pickle.dumps(spec))
        assert back.key() == spec.key(), name
        assert back.deck == spec.deck and back.inputs == spec.inputs, name
        assert callable(back.extract), name


def test_drop_guide_and_pile_specs_pickle_plainly(pinned_version):
    """Module-level extractors (or partials of them) pickle by reference. The incline's
    extractor is a lambda: only Dask's cloudpickle fallback carries it (see above)."""
    specs = every_experiment_spec()
    for name in ("drop", "guide", "pile"):
        back = pickle.loads(pickle.dumps(specs[name]))
        assert back.key() == specs[name].key(), name
    from campaign_specs import read_value

    assert pickle.loads(pickle.dumps(value_spec(2.0))).extract is read_value


# --------------------------------------------------------------------------- choosing a backend


def test_one_worker_runs_inline_and_small_batches_use_threads():
    one = Executor(ExecutorConfig(workers=1))
    assert one.backend_for(40) == "inline"
    two = Executor(ExecutorConfig(workers=2))
    assert two.backend_for(1) == "inline"
    assert two.backend_for(LOCAL_DASK_MIN_RUNS - 1) == "threads"
    assert two.backend_for(LOCAL_DASK_MIN_RUNS) == "dask"
    assert Executor(ExecutorConfig(workers=2, cluster="threads")).backend_for(100) == "threads"
    assert Executor(ExecutorConfig(workers=2, cluster="local")).backend_for(1) == "dask"
    remote = Executor(ExecutorConfig(scheduler="tcp://127.0.0.1:8786", workers=1))
    assert remote.backend_for(1) == "dask"  # never on the submitting machine


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"queue": "short"}, "queue"),
        ({"cluster": "local", "walltime": "01:00:00"}, "walltime"),
        ({"cluster": "slurm", "scheduler": "tcp://127.0.0.1:8786"}, "not both"),
        ({"cluster": "kubernetes"}, "unknown cluster"),
    ],
)
def test_executor_options_that_do_not_fit_together_are_refused(changes, needle):
    with pytest.raises(ExecutorError, match=needle):
        ExecutorConfig(**changes)


def test_a_slurm_cluster_asks_for_the_queue_walltime_cores_and_memory():
    cluster = jobqueue_cluster(
        ExecutorConfig(
            cluster="slurm",
            queue="short",
            walltime="00:30:00",
            cores=4,
            memory="8GiB",
            account="agri",
        )
    )
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    for line in ("#SBATCH -p short", "#SBATCH -t 00:30:00", "#SBATCH -A agri", "--mem=8G"):
        assert line in script
    assert "--nthreads 1" in script and "--nworkers 4" in script  # one LIGGGHTS per worker


@pytest.fixture
def dask_config():
    """Dask's config as it was before the test (a cluster config file goes into it)."""
    import copy

    import dask.config

    saved = copy.deepcopy(dask.config.config)
    yield
    dask.config.config.clear()
    dask.config.config.update(saved)


def test_a_pbs_cluster_takes_what_the_options_leave_from_a_config_file(tmp_path, dask_config):
    config = tmp_path / "jobqueue.yaml"
    config.write_text(
        "jobqueue:\n  pbs:\n    job-script-prologue: ['module load liggghts']\n    memory: 4GiB\n"
    )
    cluster = jobqueue_cluster(
        ExecutorConfig(cluster="pbs", queue="workq", cores=2, cluster_config=config)
    )
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#PBS -q workq" in script and "ncpus=2" in script and "mem=4" in script
    assert "module load liggghts" in script


def test_the_cli_refuses_batch_options_without_a_batch_cluster(tmp_path):
    proc = potatodem("calibrate", "restitution", "--queue", "short", "--runs", tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "slurm or pbs" in proc.stderr


# --------------------------------------------------------------------------- locks, no binary


def test_lost_atoms_add_up_the_drops_of_the_thermo_atoms_column():
    log = (
        "    Step    Atoms            CPU \n       0        0              0 \n"
        "INFO: Particle insertion insert: inserted 1 particle templates\n"
        "       1       10    0.0005 \nLoop time of 0.0005 on 1 procs for 1 steps\n"
        "    Step    Atoms            CPU \n       1       10              0 \n"
        "     100        7    0.01 \n     200        7    0.02 \nLoop time of 0.02 on 1\n"
    )
    assert engine.thermo_atoms(log) == [0, 10, 10, 7, 7]
    assert engine.lost_atoms(log) == 3


def test_a_process_waiting_on_a_lock_that_is_removed_locks_the_new_one(tmp_path):
    lock = tmp_path / "run.lock"
    order: list[str] = []
    locked, release = threading.Event(), threading.Event()

    def wait_for_the_lock():
        with exclusive_lock(lock):
            order.append("waiter")
            locked.set()
            release.wait(5)

    with exclusive_lock(lock):
        waiter = threading.Thread(target=wait_for_the_lock)
        waiter.start()
        time.sleep(0.2)
        assert order == []  # still waiting
        lock.unlink()  # as `runs clean` does while it holds the lock
        order.append("cleaner")
    assert locked.wait(5) and order == ["cleaner", "waiter"]
    with exclusive_lock(lock, blocking=False) as got:  # the waiter holds the new file
        assert not got
    release.set()
    waiter.join(5)


# --------------------------------------------------------------------------- runs list/show/clean


def hand_made_store(root: Path) -> dict[str, str]:
    """A done, a failed, an unfinished and a running run, written by hand."""
    keys = {s: f"{i:x}" * 20 for i, s in enumerate(("done", "failed", "unfinished", "running"))}
    day = 86400
    write_json_atomic(
        root / keys["done"] / RESULT,
        {
            "label": "drop 350 mm, e = 0.7000",
            "observables": {"rebound_height_mm": 171.2},
            "engine": {"loop_time_s": 0.42},
            "started_unix": time.time() - 2 * day,
        },
    )
    write_json_atomic(
        root / keys["failed"] / ERROR,
        {"label": "drop 350 mm, e = 0.7050", "error": "LIGGGHTS failed: ERROR: bogus"},
    )
    (root / keys["unfinished"]).mkdir()
    (root / keys["unfinished"] / "in.deck").write_text("units si\n")
    (root / keys["running"]).mkdir()
    write_json_atomic(root / keys["running"] / "run.json", {"label": "drop 400 mm"})
    for key in keys.values():
        (root / f"{key}.lock").touch()
    return keys


def listed(root: Path) -> dict[str, str]:
    proc = potatodem("runs", "list", "--json", "--runs", root)
    assert proc.returncode == 0, proc.stderr
    return {row["hash"]: row["status"] for row in json.loads(proc.stdout)}


def test_runs_list_show_and_clean(tmp_path):
    root = tmp_path / "runs"
    keys = hand_made_store(root)
    with exclusive_lock(root / f"{keys['running']}.lock"):  # a campaign computing it
        assert listed(root) == {key: status for status, key in keys.items()}
        table = potatodem("runs", "list", "--runs", root)
        assert table.returncode == 0
        line = next(ln for ln in table.stdout.splitlines() if ln.startswith(keys["done"]))
        assert "done" in line and "0.42 s" in line and "2 d" in line and "e = 0.7000" in line
        assert "1 done, 1 failed, 1 running, 1 unfinished" in table.stderr

        show = potatodem("runs", "show", keys["done"][:6], "--runs", root)
        assert show.returncode == 0 and "171.2" in show.stdout and "result.json" in show.stdout
        failed = potatodem("runs", "show", keys["failed"], "--runs", root)
        assert "error: LIGGGHTS failed: ERROR: bogus" in failed.stdout
        missing = potatodem("runs", "show", "abcdef", "--runs", root)
        assert missing.returncode == 2 and "no run abcdef" in missing.stderr
        assert len(missing.stderr.strip().splitlines()) == 1

        declined = potatodem("runs", "clean", "--runs", root, input="n\n")
        assert "nothing removed" in declined.stdout
        no_answer = potatodem("runs", "clean", "--runs", root)  # no terminal, no --yes
        assert no_answer.returncode == 1 and "nothing removed" in no_answer.stderr
        assert len(listed(root)) == 4

        clean = potatodem("runs", "clean", "--yes", "--runs", root)
        assert clean.returncode == 0, clean.stderr
        assert "removed 2 runs (1 failed, 1 unfinished)" in clean.stdout
        assert listed(root) == {keys["done"]: "done", keys["running"]: "running"}
        assert not (root / f"{keys['failed']}.lock").exists()

        young = potatodem("runs", "clean", "--older-than", "3", "--yes", "--runs", root)
        assert "nothing to remove" in young.stdout
        old = potatodem("runs", "clean", "--older-than", "1", "--yes", "--runs", root)
        assert "removed 1 runs (1 done)" in old.stdout
        everything = potatodem("runs", "clean", "--all", "--yes", "--runs", root)
        assert "nothing to remove" in everything.stdout  # the running one stays
        assert listed(root) == {keys["running"]: "running"}
    assert listed(root) == {keys["running"]: "unfinished"}  # its campaign died
    potatodem("runs", "clean", "--all", "--yes", "--runs", root)
    assert listed(root) == {} and sorted(p.name for p in root.iterdir()) == []


# --------------------------------------------------------------------------- failures


@pytest.mark.liggghts
def test_a_failed_run_is_recorded_the_others_finish_and_a_rerun_retries_only_it(tmp_path):
    store = RunStore(tmp_path)
    specs = [
        value_spec(1.0),
        value_spec(2.0, deck=FAILING_DECK, label="bogus"),
        value_spec(3.0),
        value_spec(4.0, deck=LOSING_DECK, label="losing", max_lost_atoms=0),
        value_spec(5.0, sleep_s=5, label="slow", timeout_s=0.5),
    ]
    with configure(workers=2), pytest.raises(CampaignError) as caught:
        execute(store, specs)
    error = caught.value
    assert [f.spec.label for f in error.failures] == ["bogus", "losing", "slow"]
    text = str(error).splitlines()
    assert text[0].startswith("3 of 5 runs failed")
    assert "bogus_command" in text[1] and "1 atoms left the domain" in text[2]
    assert "did not finish within 0.5 s" in text[3]
    for failure in error.failures:
        record = json.loads((failure.run_dir / ERROR).read_text())
        assert record["label"] == failure.spec.label and record["error"] == failure.message
        assert not (failure.run_dir / RESULT).exists()
    done = finished_runs(tmp_path)
    assert sorted(done) == sorted(store.run_dir(s).name for s in (specs[0], specs[2]))

    # the same losing deck without a threshold is a run like any other
    lenient = value_spec(4.0, deck=LOSING_DECK, label="lenient")
    assert execute(store, [lenient])[0].result["engine"]["lost_atoms"] == 1

    with pytest.raises(CampaignError) as again:
        execute(store, specs[:2])  # only the failure runs (and fails) again
    assert [f.spec.label for f in again.value.failures] == ["bogus"]
    assert_untouched(done, finished_runs(tmp_path))


WRAPPER = """#!/bin/sh
# LIGGGHTS, except for the deck of one sweep point, which fails as a broken deck would
if [ -f in.deck ] && grep -q "coefficientRestitution.* {marker}" in.deck; then
  echo "ERROR: injected failure for this test"
  exit 1
fi
exec {liggghts} "$@"
"""


@pytest.mark.liggghts
def test_a_command_whose_run_fails_exits_2_naming_it_and_a_rerun_retries_only_it(tmp_path):
    wrapper = tmp_path / "liggghts-failing"
    marker = repr(float(np.linspace(0.684, 0.726, 3)[1]))  # the middle sweep point
    wrapper.write_text(WRAPPER.format(marker=marker, liggghts=shutil.which("liggghts")))
    wrapper.chmod(0o755)
    runs = tmp_path / "runs"
    args = (
        "calibrate",
        "restitution",
        "--preset",
        "smoke",
        "--json",
        "--runs",
        runs,
        "--out",
        tmp_path / "out",
        "--workers",
        "2",
        "--batch",  # the wrapper judges a deck when its process starts (a failing run in a
        "1",  # shared process: tests/test_campaign.py)
    )
    failed = potatodem(*args, env={"POTATODEM_LIGGGHTS": str(wrapper)})
    assert failed.returncode == 2 and failed.stdout == ""
    assert "Traceback" not in failed.stderr
    lines = [ln for ln in failed.stderr.splitlines() if ln.startswith(("potatodem:", "  drop"))]
    assert lines[-2].startswith("potatodem: error: 1 of 3 runs failed")
    assert "e = 0.7050" in lines[-1] and "injected failure" in lines[-1]
    done = finished_runs(runs)
    assert len(done) == 2

    rerun = potatodem(*args)
    assert rerun.returncode == 0, rerun.stderr
    result = json.loads(rerun.stdout)
    assert result["runs"]["reused"] == 2  # the two sweep points that had finished
    assert_untouched(done, finished_runs(runs))
    assert not list(runs.glob(f"*/{ERROR}"))


# --------------------------------------------------------------------------- several processes


@pytest.mark.liggghts
def test_two_campaigns_sharing_runs_compute_each_run_once(tmp_path):
    script = TESTS_DIR / "campaign_specs.py"
    store = tmp_path / "runs"
    values = (["1", "2", "3", "4"], ["3", "4", "5", "6"])
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), str(store), *v, "--sleep-s", "0.5"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for v in values
    ]
    outputs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [err for _, err in outputs]
    first, second = (json.loads(out) for out, _ in outputs)
    computed: dict[str, int] = {}
    results: dict[str, list] = {}
    for row in first + second:
        computed[row["key"]] = computed.get(row["key"], 0) + (not row["reused"])
        results.setdefault(row["key"], []).append(row["result"])
    assert len(computed) == 6 and set(computed.values()) == {1}
    shared = [r for r in results.values() if len(r) == 2]
    assert len(shared) == 2 and all(a == b for a, b in shared)
    assert [r["observables"]["a"] for r in (o["result"] for o in second)] == [3, 4, 5, 6]
    assert not list(store.glob("*/.*.tmp"))


@pytest.mark.liggghts
def test_a_local_dask_cluster_gives_the_results_of_threads(tmp_path):
    specs = [value_spec(v) for v in (1.0, 2.0, 3.0)] + [
        value_spec(9.0, deck=FAILING_DECK, label="bogus")
    ]
    with configure(workers=2, cluster="local") as executor:
        with pytest.raises(CampaignError) as caught:
            execute(RunStore(tmp_path / "dask"), specs)
        assert executor.describe("dask") == "local Dask cluster, 2 workers"
        pids = {json.loads(p.read_text())["pid"] for p in (tmp_path / "dask").glob("*/result.json")}
    assert [f.spec.label for f in caught.value.failures] == ["bogus"]
    assert os.getpid() not in pids  # ran in the worker processes
    with configure(workers=2, cluster="threads"):
        threads = execute(RunStore(tmp_path / "threads"), specs[:3])
    dask_results = [RunStore(tmp_path / "dask").result(s) for s in specs[:3]]
    assert [r["observables"] for r in dask_results] == [o.result["observables"] for o in threads]


def dask_command(*args) -> list[str]:
    dask = Path(sys.executable).with_name("dask")
    return [str(dask), *args] if dask.exists() else [sys.executable, "-m", "dask", *args]


@pytest.mark.liggghts
def test_a_campaign_through_a_dask_scheduler_equals_the_local_one(tmp_path, reference):
    scheduler_file = tmp_path / "scheduler.json"
    logs = tmp_path / "logs"
    logs.mkdir()
    env = {**os.environ, "PYTHONPATH": str(TESTS_DIR)}
    processes = []

    def start(name, *args):
        with open(logs / f"{name}.log", "w") as log:
            proc = subprocess.Popen(
                dask_command(*args),
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
                stdin=subprocess.DEVNULL,
            )
        processes.append(proc)
        return proc

    try:
        start(
            "scheduler",
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        )
        deadline = time.time() + 60
        while not scheduler_file.exists() and time.time() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        workers = [
            start(
                f"worker{i}",
                "worker",
                address,
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
                "--host",
                "127.0.0.1",
                "--name",
                f"w{i}",
            )
            for i in range(2)
        ]
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)

        runs = tmp_path / "runs"
        proc = potatodem(
            *SMOKE_CALIBRATION, "--scheduler", address, "--runs", runs, "--out", tmp_path / "out"
        )
        assert proc.returncode == 0, proc.stderr + "".join(p.read_text() for p in logs.iterdir())
        assert f"Dask scheduler {address}" in proc.stderr  # the progress says where
        result = json.loads(proc.stdout)
        for key in SCIENCE:
            assert result[key] == reference[key], key
        pids = {json.loads(p.read_text())["pid"] for p in runs.glob(f"*/{RESULT}")}
        assert pids <= {w.pid for w in workers} and len(pids) == 2  # both workers ran runs
    finally:
        for proc in reversed(processes):  # the workers first, then their scheduler
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


# --------------------------------------------------------------------------- kill -9


def liggghts_in(runs: Path) -> list[int]:
    """LIGGGHTS processes still working in the run store."""
    import psutil

    found = []
    for proc in psutil.process_iter(["name"]):
        try:
            if "liggghts" in (proc.info["name"] or "") and str(runs) in proc.cwd():
                found.append(proc.pid)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return found


@pytest.mark.liggghts
def test_a_campaign_killed_again_and_again_redoes_only_unfinished_runs(tmp_path, reference):
    runs, out = tmp_path / "runs", tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "potatodem",
        *SMOKE_CALIBRATION,
        "--quiet",
        "--workers",
        "2",
        "--runs",
        str(runs),
        "--out",
        str(out),
    ]
    rng = random.Random(20261213)
    finished: dict[str, tuple] = {}
    kills = 0
    for _ in range(10):
        proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # kill at a random moment after this attempt finished at least one more run
        deadline = time.time() + 60
        while (
            proc.poll() is None
            and time.time() < deadline
            and len(finished_runs(runs)) <= len(finished)
        ):
            time.sleep(0.01)
        # (a short while: a smoke run takes a few tenths of a second, and three kills must
        # leave runs unfinished for the resumed command to do)
        time.sleep(rng.uniform(0.0, 0.15))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)  # the command only: its LIGGGHTS must follow
            kills += 1
        proc.wait()
        time.sleep(0.1)
        assert liggghts_in(runs) == []
        now = finished_runs(runs)
        assert_untouched(finished, now)
        finished = now
        if kills >= 3 or (out / "restitution-tuber-steel" / RESULT).exists():
            break
    assert kills >= 3
    assert 0 < len(finished) < reference["runs"]["count"]

    resumed = potatodem(
        *SMOKE_CALIBRATION, "--quiet", "--workers", "2", "--runs", runs, "--out", out
    )
    assert resumed.returncode == 0, resumed.stderr
    result = json.loads(resumed.stdout)
    assert_untouched(finished, finished_runs(runs))
    assert result["runs"]["reused"] == len(finished)
    assert result["runs"]["hashes"] == reference["runs"]["hashes"]
    for key in SCIENCE:
        assert result[key] == reference[key], key
