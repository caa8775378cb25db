"""Runs and campaigns: a run directory is named by what determines the run, its result is
written last and atomically, a finished run is reused and a killed one redone."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from potatodem import campaign, engine
from potatodem.campaign import RESULT, RunSpec, RunStore, execute, write_json_atomic
from potatodem.errors import EngineError

DECK = """\
units si
atom_style sphere
atom_modify map array sort 0 0
boundary f f f
region domain block 0 1 0 1 0 1 units box
create_box 1 domain
timestep 1e-5
fix grav all gravity 9.81 vector 0 0 -1
variable a equal {value}
print "value ${{a}}" file out.txt
run 10
"""


PLATE = {"plate.stl": "solid plate\nendsolid plate\n"}


class ReadValue:
    """An extractor that reads ``out.txt`` and counts how often it was asked to."""

    def __init__(self):
        self.calls: list[Path] = []
        self._lock = threading.Lock()

    def __call__(self, run_dir: Path) -> dict:
        with self._lock:
            self.calls.append(Path(run_dir))
        word, value = (Path(run_dir) / "out.txt").read_text().split()
        assert word == "value"
        return {"a": float(value)}


def spec_for(value: float = 2, extract=None, label: str | None = None, **changes) -> RunSpec:
    fields = dict(
        label=label or f"a={value}",
        deck=DECK.format(value=value),
        extract=extract or ReadValue(),
        extractor="value/1",
    )
    fields.update(changes)
    return RunSpec(**fields)


@pytest.fixture
def pinned_version(monkeypatch):
    """Keys without starting the binary: LIGGGHTS 3.8.0 as `liggghts -h` reports it."""
    monkeypatch.setattr(engine, "version", lambda: "LIGGGHTS-PUBLIC 3.8.0")


# --------------------------------------------------------------------------- keys


def test_the_key_of_a_run_is_stable(pinned_version):
    first = spec_for(2, inputs=dict(PLATE))
    again = spec_for(2, inputs=dict(PLATE))
    assert first.key() == again.key()
    assert len(first.key()) == 20 and set(first.key()) <= set("0123456789abcdef")


@pytest.mark.parametrize(
    "changes",
    [
        {"deck": DECK.format(value=2) + "# a comment is still another deck\n"},
        {"deck": DECK.format(value=3)},
        {"inputs": {}},
        {"inputs": {"plate.stl": "solid other\nendsolid other\n"}},
        {"inputs": {"plate_400mm.stl": PLATE["plate.stl"]}},
        {"inputs": {**PLATE, "clump.txt": "0 0 0 0.008\n"}},
        {"extractor": "value/2"},
    ],
    ids=["comment", "value", "no-input", "input-text", "input-name", "extra-input", "extractor"],
)
def test_the_key_changes_with_the_deck_its_inputs_or_the_extractor(pinned_version, changes):
    base = spec_for(2, inputs=PLATE)
    changed = spec_for(2, **{"inputs": PLATE, **changes})
    assert changed.key() != base.key()


def test_a_new_liggghts_version_is_a_new_run(monkeypatch):
    monkeypatch.setattr(engine, "version", lambda: "LIGGGHTS-PUBLIC 3.8.0")
    old = spec_for(2).key()
    monkeypatch.setattr(engine, "version", lambda: "LIGGGHTS-PUBLIC 3.8.1")
    assert spec_for(2).key() != old


def test_label_parameters_and_timeout_do_not_change_the_run(pinned_version):
    base = spec_for(2, label="drop 350 mm")
    relabelled = spec_for(2, label="drop again", parameters={"note": 1}, timeout_s=10.0)
    assert relabelled.key() == base.key()
    assert RunStore(Path("store")).run_dir(relabelled) == Path("store") / base.key()


# --------------------------------------------------------------------------- atomic JSON


def test_write_json_atomic_stores_numpy_values_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / "deep" / RESULT
    write_json_atomic(
        path,
        {
            "rebound_mm": np.float64(174.3),
            "com_m": np.array([0.0, 0.0, -0.01]),
            "run_dir": tmp_path,
            "n": np.int64(26),
        },
    )
    assert json.loads(path.read_text()) == {
        "rebound_mm": 174.3,
        "com_m": [0.0, 0.0, -0.01],
        "run_dir": str(tmp_path),
        "n": 26,
    }
    assert [p.name for p in path.parent.iterdir()] == [RESULT]


def test_a_failed_write_keeps_the_old_result_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / RESULT
    write_json_atomic(path, {"rebound_mm": 175.0})
    with pytest.raises(TypeError):
        write_json_atomic(path, {"rebound_mm": object()})
    assert json.loads(path.read_text()) == {"rebound_mm": 175.0}
    assert [p.name for p in tmp_path.iterdir()] == [RESULT]


# --------------------------------------------------------------------------- the store, no binary


def test_a_finished_run_is_reused_without_starting_liggghts(tmp_path, pinned_version, monkeypatch):
    def no_liggghts(*args, **kwargs):
        raise AssertionError("LIGGGHTS started for a finished run")

    monkeypatch.setattr(engine, "run", no_liggghts)
    extract = ReadValue()
    spec = spec_for(2, extract=extract)
    store = RunStore(tmp_path)
    write_json_atomic(store.run_dir(spec) / RESULT, {"observables": {"a": 2.0}})
    assert store.is_done(spec)
    outcome = store.run(spec)
    assert outcome.reused and outcome.result["observables"] == {"a": 2.0}
    assert extract.calls == []


def test_outputs_that_cannot_be_read_are_an_engine_error_and_no_result(
    tmp_path, pinned_version, monkeypatch
):
    def ran(deck, run_dir, inputs, timeout_s, stop_marker, reuse=1):
        run_dir.mkdir(parents=True, exist_ok=True)
        return engine.EngineRun(run_dir, 0, 0.1, 0.05)

    monkeypatch.setattr(engine, "run", ran)
    spec = spec_for(2, extract=ReadValue(), label="drop 350 mm")  # no out.txt was written
    store = RunStore(tmp_path)
    with pytest.raises(EngineError, match="drop 350 mm") as caught:
        store.run(spec)
    assert str(store.run_dir(spec)) in str(caught.value)
    assert not store.is_done(spec)


# --------------------------------------------------------------------------- the store, real runs


@pytest.mark.liggghts
def test_a_run_writes_its_result_last_with_the_engine_times(tmp_path):
    extract = ReadValue()
    spec = spec_for(2, extract=extract, parameters={"a": 2})
    store = RunStore(tmp_path)
    outcome = store.run(spec)
    assert not outcome.reused
    assert outcome.run_dir == tmp_path / spec.key()
    assert outcome.result["observables"] == {"a": 2.0}
    assert outcome.result["parameters"] == {"a": 2}
    assert outcome.result["label"] == "a=2" and outcome.result["extractor"] == "value/1"
    times = outcome.result["engine"]
    assert times["liggghts_version"] == engine.version()
    assert times["loop_time_s"] > 0
    assert times["wall_time_s"] >= times["loop_time_s"]
    assert json.loads((outcome.run_dir / RESULT).read_text()) == outcome.result
    assert not [p for p in outcome.run_dir.iterdir() if p.name.endswith(".tmp")]
    assert extract.calls == [outcome.run_dir]


@pytest.mark.liggghts
def test_a_second_ask_reuses_the_run_without_reading_it_again(tmp_path):
    extract = ReadValue()
    spec = spec_for(2, extract=extract)
    first = RunStore(tmp_path).run(spec)
    again = RunStore(tmp_path).run(spec)  # as a second process pointing at the same store
    assert again.reused and again.run_dir == first.run_dir
    assert again.result == first.result
    assert len(extract.calls) == 1


@pytest.mark.liggghts
def test_a_killed_run_is_wiped_and_redone(tmp_path):
    extract = ReadValue()
    spec = spec_for(2, extract=extract)
    store = RunStore(tmp_path)
    half_done = store.run_dir(spec)
    half_done.mkdir(parents=True)
    (half_done / "dump_custom.txt").write_text("ITEM: TIMESTEP\n10")  # cut short by a kill
    outcome = store.run(spec)
    assert not outcome.reused
    assert not (half_done / "dump_custom.txt").exists()
    assert (half_done / RESULT).exists() and (half_done / "out.txt").exists()
    assert len(extract.calls) == 1


@pytest.mark.liggghts
def test_a_failed_run_leaves_no_result_so_it_is_tried_again(tmp_path):
    spec = spec_for(2, deck="units si\nbogus_command 1\n")
    store = RunStore(tmp_path)
    for _ in range(2):
        with pytest.raises(EngineError, match="bogus_command"):
            store.run(spec)
        assert not store.is_done(spec)


@pytest.mark.liggghts
def test_two_workers_return_outcomes_in_the_order_of_the_specs(tmp_path):
    extract = ReadValue()
    specs = [spec_for(v, extract=extract) for v in (3, 1, 2)]
    lines: list[str] = []
    outcomes = execute(RunStore(tmp_path), specs, workers=2, report=lines.append)
    assert [o.spec.label for o in outcomes] == ["a=3", "a=1", "a=2"]
    assert [o.result["observables"]["a"] for o in outcomes] == [3.0, 1.0, 2.0]
    assert not any(o.reused for o in outcomes)
    assert sorted(lines) == sorted(
        f"  a={v}: ran in {o.result['engine']['wall_time_s']:.1f} s ({o.run_dir.name})"
        for v, o in zip((3, 1, 2), outcomes, strict=True)
    )
    again = execute(RunStore(tmp_path), specs, workers=2)
    assert all(o.reused for o in again) and len(extract.calls) == 3


def test_default_workers_is_at_least_one():
    assert campaign.default_workers() >= 1


# --------------------------------------------------------------------------- sessions
@pytest.mark.liggghts
def test_runs_sharing_a_process_are_each_filed_and_a_failing_one_fails_alone(tmp_path):
    from potatodem.campaign import CampaignError
    from potatodem.executor import ExecutorConfig, configure

    extract = ReadValue()
    good = [spec_for(v, extract=extract) for v in (1, 2, 3)]
    bad = spec_for(9, extract=extract, deck="units si\nbogus_command 1\n")
    store = RunStore(tmp_path)
    engine.close_sessions()
    with configure(ExecutorConfig(workers=1, batch=16)):
        with pytest.raises(CampaignError) as caught:
            execute(store, [good[0], bad, good[1], good[2]])
    assert len(caught.value.failures) == 1
    assert "bogus_command" in caught.value.failures[0].message
    assert not store.is_done(bad) and (store.run_dir(bad) / "error.json").exists()
    for spec in good:
        result = store.result(spec)
        assert result["observables"]["a"] == float(spec.label.split("=")[1])
        assert (store.run_dir(spec) / "log.liggghts").read_text().count("Loop time of") == 1
    # the runs shared processes: LIGGGHTS's start-up banner is in none of their screens
    assert not any(
        "LIGGGHTS (Version" in (store.run_dir(s) / "screen.txt").read_text() for s in good
    )
    again = execute(store, good)
    assert all(o.reused for o in again) and len(extract.calls) == 3
    engine.close_sessions()
