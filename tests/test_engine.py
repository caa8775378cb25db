"""The LIGGGHTS driver: decks that cannot carry a stray command, parsers read against files
LIGGGHTS 3.8.0 really wrote, and runs that fail loudly with LIGGGHTS's own words."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from potatodem import engine, shapes
from potatodem.errors import DeckValueError, EngineError, PotatodemError
from potatodem.experiments import drop
from potatodem.materials import rayleigh_time_step
from potatodem.presets import get_preset
from potatodem.resources import templates_dir


def squeezed(text: str) -> list[str]:
    """Deck lines with runs of whitespace collapsed (LIGGGHTS does not care about alignment)."""
    return [" ".join(line.split()) for line in text.splitlines()]


# --------------------------------------------------------------------------- deck values


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (3, "3"),
        (np.int64(2000), "2000"),
        (0.35, "0.35"),
        (1e-4, "0.0001"),
        (np.float64(2.0e11), "200000000000.0"),
        (True, "yes"),
        (False, "no"),
        ([3.618e6, 2.0e11], "3618000.0 200000000000.0"),
        ((0.79, 0.707, 0.707, 0.5), "0.79 0.707 0.707 0.5"),
        (np.array([1, 2]), "1 2"),
        ("plate.stl", "plate.stl"),
        ("meshes/plate_400mm.stl", "meshes/plate_400mm.stl"),
        ("dutch15", "dutch15"),
    ],
)
def test_deck_values_format_as_liggghts_reads_them(value, text):
    assert engine.deck_value(value) == text


def test_a_boolean_is_yes_or_no_never_one_or_zero():
    # bool is a subclass of int: soft_particles 1 would not parse
    assert engine.deck_value([True, 1]) == "yes 1"


@pytest.mark.parametrize(
    "value", [math.nan, math.inf, -math.inf, np.float64("nan"), [0.5, math.nan]]
)
def test_a_non_finite_number_is_refused(value):
    with pytest.raises(DeckValueError, match="non-finite"):
        engine.deck_value(value)


@pytest.mark.parametrize(
    "value",
    [
        "dutch15\nshell touch x",  # newline: a second command
        "two words",
        "tab\there",
        "${a}",
        "cost$",
        "plate.stl#comment",
        "a&b",
        "'quoted'",
        '"quoted"',
        "../plate.stl",
        "meshes/../../etc",
        "/tmp/plate.stl",
        "-echo",
        "",
    ],
)
def test_a_string_that_could_carry_a_command_is_refused(value):
    with pytest.raises(DeckValueError, match="refusing"):
        engine.deck_value(value)


def test_a_name_ending_in_a_newline_is_refused():
    with pytest.raises(DeckValueError):
        engine.deck_value("dutch15\n")


@pytest.mark.parametrize("value", [None, {"a": 1}, b"plate.stl"])
def test_values_of_other_types_are_refused(value):
    with pytest.raises(DeckValueError):
        engine.deck_value(value)


# --------------------------------------------------------------------------- render


@pytest.fixture
def small_templates(tmp_path):
    (tmp_path / "partials").mkdir()
    (tmp_path / "partials" / "step.j2").write_text("timestep {{ time_step_s }}\n")
    (tmp_path / "partials" / "mesh.j2").write_text(
        "fix plate all mesh/surface file {{ plate_mesh }} type 2\n"
        '{% include "partials/step.j2" %}\n'
    )
    (tmp_path / "main.j2").write_text(
        'units si\n{% include "partials/mesh.j2" %}\nrun {{ n_steps }}\n'
    )
    return tmp_path


def test_a_deck_renders_every_value_through_deck_value(small_templates):
    deck = engine.render(
        "main.j2",
        {"plate_mesh": "plate.stl", "time_step_s": 5e-5, "n_steps": 6458},
        search_path=small_templates,
    )
    assert deck.splitlines() == [
        "units si",
        "fix plate all mesh/surface file plate.stl type 2",
        "timestep 5e-05",
        "run 6458",
    ]


def test_a_variable_missing_from_the_context_is_a_deck_error(small_templates):
    with pytest.raises(DeckValueError):
        engine.render(
            "main.j2", {"plate_mesh": "plate.stl", "time_step_s": 5e-5}, search_path=small_templates
        )


def test_a_variable_missing_in_a_partial_is_a_deck_error_too(small_templates):
    with pytest.raises(DeckValueError):
        engine.render(
            "main.j2", {"plate_mesh": "plate.stl", "n_steps": 10}, search_path=small_templates
        )


def test_the_deck_error_names_the_missing_variable(small_templates):
    with pytest.raises(DeckValueError, match="n_steps"):
        engine.render(
            "main.j2", {"plate_mesh": "plate.stl", "time_step_s": 5e-5}, search_path=small_templates
        )


def test_a_dataset_value_with_a_newline_cannot_reach_a_rendered_deck(small_templates):
    hostile = {"plate_mesh": "dutch15\nshell touch /tmp/x", "time_step_s": 5e-5, "n_steps": 1}
    with pytest.raises(DeckValueError, match="refusing"):
        engine.render("main.j2", hostile, search_path=small_templates)


def test_a_bad_value_inside_a_list_is_refused(tmp_path):
    (tmp_path / "box.j2").write_text("region domain block {{ box }} units box\n")
    with pytest.raises(DeckValueError, match="non-finite"):
        engine.render("box.j2", {"box": [-0.25, 0.25, math.inf]}, search_path=tmp_path)


def test_a_missing_template_is_an_engine_error(tmp_path):
    with pytest.raises(EngineError, match="nothing.j2"):
        engine.render("nothing.j2", {}, search_path=tmp_path)


def test_template_source_carries_every_partial_so_editing_one_changes_the_run_key(small_templates):
    source = engine.template_source("main.j2", search_path=small_templates)
    assert "== main.j2" in source
    assert "mesh/surface file {{ plate_mesh }}" in source
    assert "timestep {{ time_step_s }}" in source  # a partial of a partial
    (small_templates / "partials" / "step.j2").write_text("timestep {{ time_step_s }} # 2\n")
    assert engine.template_source("main.j2", search_path=small_templates) != source


def test_the_drop_deck_source_includes_its_four_partials():
    source = engine.template_source("drop.in.j2")
    for partial in ("header", "materials", "contact", "output"):
        name = f"partials/{partial}.j2"
        assert f"== {name}" in source
        assert (templates_dir() / name).read_text() in source


# --------------------------------------------------------------------------- the drop deck


@pytest.fixture(scope="module")
def ten_sphere_clump():
    return shapes.fill_with_spheres(shapes.single_cut_normal(0.05, 0.04, 0.028), 10)


def test_a_350_mm_drop_deck_with_e_0_707_is_complete_and_ready_for_liggghts(card, ten_sphere_clump):
    smoke = get_preset("smoke")
    spec = drop.drop_spec(card, ten_sphere_clump, 0.35, smoke, label="drop 350 mm")
    lines = squeezed(spec.deck)
    assert "{{" not in spec.deck and "{%" not in spec.deck and "}}" not in spec.deck
    assert "soft_particles yes" in lines
    assert "hard_particles yes" in lines
    assert "atom_modify map array sort 0 0" in lines
    assert (
        "fix mat_e all property/global coefficientRestitution peratomtypepair 3 "
        "0.79 0.707 0.79 0.707 0.5 0.707 0.79 0.707 0.79"
    ) in lines
    assert (
        "fix mat_mu all property/global coefficientFriction peratomtypepair 3 "
        "0.453 0.445 0.453 0.445 0.3 0.445 0.453 0.445 0.453"
    ) in lines
    assert (
        "fix mat_E all property/global youngsModulus peratomtype 3618000.0 200000000000.0 "
        "3618000.0" in lines
    )
    # at most 20 % of the Rayleigh step of the smallest sphere, as the study runs it
    dt = spec.parameters["time_step_s"]
    assert f"timestep {dt!r}" in lines
    assert (
        0
        < dt
        <= 0.20
        * rayleigh_time_step(ten_sphere_clump.min_radius_m, 1200, 1.34e6, 0.35)
        * (1 + 1e-12)
    )
    # the record spans the fall and a full rise: 2 sqrt(2 h / g) and a margin
    n_steps = int(next(ln for ln in lines if ln.startswith("run ") and ln != "run 1")[4:])
    assert n_steps * dt >= 2 * math.sqrt(2 * 0.35 / 9.81)
    template = next(ln for ln in lines if "particletemplate/multisphere" in ln)
    assert "nspheres 10 " in template and "spheres file clump.txt" in template
    assert len(spec.inputs["clump.txt"].splitlines()) == 10
    assert spec.inputs["plate.stl"].startswith("solid")
    assert spec.parameters["restitution_potato_wall"] == 0.707


def test_a_drop_from_another_height_is_another_run(card, ten_sphere_clump, monkeypatch):
    monkeypatch.setattr(engine, "version", lambda: "LIGGGHTS-PUBLIC 3.8.0")
    smoke = get_preset("smoke")
    high = drop.drop_spec(card, ten_sphere_clump, 0.35, smoke, label="350")
    low = drop.drop_spec(card, ten_sphere_clump, 0.30, smoke, label="300")
    assert high.key() != low.key()


@pytest.mark.parametrize("height_m", [0.0, -0.35, 6.0, math.nan])
def test_a_release_height_outside_0_to_5_m_is_refused(card, ten_sphere_clump, height_m):
    with pytest.raises(PotatodemError, match="release height"):
        drop.drop_spec(card, ten_sphere_clump, height_m, get_preset("smoke"), label="bad")


@pytest.mark.liggghts
def test_a_50_mm_smoke_drop_runs_and_bounces_once(card, ten_sphere_clump, tmp_path):
    spec = drop.drop_spec(
        card.with_pair("friction", "potato", "steel", 0.0),
        ten_sphere_clump,
        0.05,
        get_preset("smoke"),
        label="drop 50 mm",
    )
    result = engine.run(spec.deck, tmp_path / "run", spec.inputs)
    out = spec.extract(result.run_dir)
    assert out["release_gap_mm"] == pytest.approx(50.0, abs=0.3)
    assert 0.0 < out["rebound_height_mm"] < out["release_gap_mm"]
    assert out["impact_speed_m_s"] == pytest.approx(math.sqrt(2 * 9.81 * 0.05), rel=0.03)
    assert 0.3 < out["apparent_restitution"] < 0.85
    assert result.loop_time_s > 0


# --------------------------------------------------------------------------- parsers


def test_dump_custom_reads_two_frames_of_six_spheres_with_a_step_column(liggghts_fixtures):
    atoms = engine.parse_dump_custom(liggghts_fixtures / "dump_custom.txt")
    assert list(atoms.columns) == [
        "step",
        "id",
        "type",
        "mol",
        "x",
        "y",
        "z",
        "vx",
        "vy",
        "vz",
        "radius",
    ]
    # the frame at step 0 (before insertion) is empty and adds no rows
    assert atoms["step"].tolist() == [1000] * 6 + [2000] * 6
    at_1000 = atoms[atoms["step"] == 1000].set_index("id")
    assert float(at_1000.loc[1, "x"]) == 0.0262324
    assert float(at_1000.loc[1, "z"]) == 0.156368
    assert float(at_1000.loc[1, "radius"]) == 0.008
    assert float(at_1000.loc[5, "vz"]) == -0.980509
    at_2000 = atoms[atoms["step"] == 2000].set_index("id")
    assert float(at_2000.loc[6, "vz"]) == 0.0659584
    # two 3-sphere clumps, both potato
    assert sorted(set(atoms["mol"].astype(int))) == [1, 2]
    assert set(atoms["type"].astype(int)) == {1}


def test_dump_local_reads_two_bodies_per_frame_after_an_empty_first_frame(liggghts_fixtures):
    bodies = engine.parse_dump_local(liggghts_fixtures / "dump_local.txt")
    assert list(bodies.columns) == ["step", "c_ida", "c_xcm[1]", "c_xcm[2]", "c_xcm[3]"]
    assert bodies["step"].tolist() == [1000, 1000, 2000, 2000]
    assert bodies["c_ida"].astype(int).tolist() == [1, 2, 1, 2]
    assert float(bodies.iloc[1]["c_xcm[3]"]) == 0.0289571
    assert float(bodies.iloc[2]["c_xcm[3]"]) == 0.0108409


def test_dump_columns_are_numbers_not_objects(liggghts_fixtures):
    atoms = engine.parse_dump_custom(liggghts_fixtures / "dump_custom.txt")
    bodies = engine.parse_dump_local(liggghts_fixtures / "dump_local.txt")
    assert all(pd.api.types.is_numeric_dtype(atoms[c]) for c in atoms.columns)
    assert all(pd.api.types.is_numeric_dtype(bodies[c]) for c in bodies.columns)


def test_fix_print_file_is_read_with_its_title_as_columns(liggghts_fixtures):
    path = liggghts_fixtures / "print.txt"
    track = engine.parse_print(path)
    assert list(track.columns) == ["t_s", "z_m"]
    assert track["t_s"].tolist() == [0.05, 0.1, 0.15, 0.2]
    np.testing.assert_array_equal(track.to_numpy(), np.loadtxt(path, skiprows=1))
    assert track["z_m"].iloc[-1] == 0.0108409000055272


def test_the_printed_height_at_0_2_s_is_body_1_in_the_local_dump_at_step_2000(liggghts_fixtures):
    track = engine.parse_print(liggghts_fixtures / "print.txt")
    bodies = engine.parse_dump_local(liggghts_fixtures / "dump_local.txt")
    body_1 = bodies[(bodies["step"] == 2000) & (bodies["c_ida"] == 1)]
    assert track["z_m"].iloc[-1] == pytest.approx(float(body_1["c_xcm[3]"].iloc[0]), abs=1e-7)


def test_fix_ave_time_file_is_read_with_its_second_comment_line_as_columns(liggghts_fixtures):
    averages = engine.parse_ave_time(liggghts_fixtures / "ave_time.txt")
    assert list(averages.columns) == ["TimeStep", "v_z1"]
    assert averages["TimeStep"].tolist() == [500, 1000, 1500, 2000]
    assert averages["v_z1"].tolist() == [0.200005, 0.173052, 0.121574, 0.0460483]


def test_a_falling_body_averaged_over_the_last_400_steps_sits_above_its_instant_height(
    liggghts_fixtures,
):
    averages = engine.parse_ave_time(liggghts_fixtures / "ave_time.txt").set_index("TimeStep")
    track = engine.parse_print(liggghts_fixtures / "print.txt")
    at_1000 = track.loc[track["t_s"] == 0.1, "z_m"].iloc[0]  # dt 1e-4 s
    assert averages.loc[1000, "v_z1"] > at_1000


def test_a_dump_without_frames_is_an_empty_table(tmp_path):
    (tmp_path / "empty.txt").write_text("")
    assert engine.parse_dump_custom(tmp_path / "empty.txt").empty
    assert engine.parse_dump_local(tmp_path / "empty.txt").empty


# --------------------------------------------------------------------------- log


def test_loop_time_is_read_from_the_log(liggghts_fixtures):
    log = (liggghts_fixtures / "log.fixtures").read_text()
    assert engine.loop_time(log) == pytest.approx(0.0068986, rel=1e-12)
    # a deck with two runs (the drop deck's "run 1" then "run N") sums both
    assert engine.loop_time(log + log) == pytest.approx(2 * 0.0068986, rel=1e-12)
    assert engine.loop_time("units si\n") == 0.0


def test_the_multisphere_energy_warning_is_not_worth_showing(liggghts_fixtures):
    log = (liggghts_fixtures / "log.fixtures").read_text()
    assert "Energy calculated for multisphere particles" in log
    assert engine.important_warnings(log) == []


def test_other_warnings_are_shown_once_each_in_order(liggghts_fixtures):
    log = (liggghts_fixtures / "log.fixtures").read_text() + (
        "WARNING: Lost atoms: original 10 current 9 (./src/thermo.cpp:415)\n"
        "  WARNING: time-step is 25 % of Rayleigh time (./src/fix_check_timestep_gran.cpp:1)\n"
        "WARNING: Lost atoms: original 10 current 9 (./src/thermo.cpp:415)\n"
    )
    assert engine.important_warnings(log) == [
        "WARNING: Lost atoms: original 10 current 9 (./src/thermo.cpp:415)",
        "WARNING: time-step is 25 % of Rayleigh time (./src/fix_check_timestep_gran.cpp:1)",
    ]


# --------------------------------------------------------------------------- run

TINY_DECK = """\
units si
atom_style sphere
atom_modify map array sort 0 0
boundary f f f
region domain block 0 1 0 1 0 1 units box
create_box 1 domain
timestep 1e-5
fix grav all gravity 9.81 vector 0 0 -1
variable a equal 2
print "value ${a}" file out.txt
run N_STEPS
"""


def tiny_deck(n_steps: int) -> str:
    """An empty box under gravity that prints "value 2" into out.txt and runs ``n_steps``."""
    return TINY_DECK.replace("N_STEPS", str(n_steps))


def test_a_missing_binary_says_how_to_install_liggghts(tmp_path, monkeypatch):
    monkeypatch.setenv("POTATODEM_LIGGGHTS", "liggghts-not-installed-here")
    with pytest.raises(EngineError, match="apt-get") as caught:
        engine.run(tiny_deck(10), tmp_path / "run")
    assert "POTATODEM_LIGGGHTS" in str(caught.value)
    assert not (tmp_path / "run").exists()


FLAKY_HELP = """#!/bin/sh
# the first answer is a stray MPI line with this process's id; the next is LIGGGHTS's own
if [ -e {state} ]; then
    echo "LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled by a test)"
else
    touch {state}
    echo "[host:$$] shmem: mmap: an error occurred"
fi
"""


def test_the_version_every_run_hash_holds_is_asked_again_and_never_a_stray_line(
    tmp_path, monkeypatch
):
    fake = tmp_path / "liggghts-flaky"
    fake.write_text(FLAKY_HELP.format(state=tmp_path / "answered-once"))
    fake.chmod(0o755)
    monkeypatch.setenv("POTATODEM_LIGGGHTS", str(fake))
    engine.version.cache_clear()
    try:
        assert engine.version() == "LIGGGHTS-PUBLIC 3.8.0"
        (tmp_path / "answered-once").unlink()
        fake.write_text('#!/bin/sh\necho "[host:$$] shmem: mmap: an error occurred"\n')
        engine.version.cache_clear()
        with pytest.raises(EngineError, match="did not say its version.*shmem"):
            engine.version()
    finally:
        engine.version.cache_clear()


FLAKY_START = """#!/bin/sh
# the first start dies as a starved MPI does, before the deck; the next is LIGGGHTS itself
if [ -e {state} ]; then
    echo started >> {count}
    exec {real} "$@"
else
    touch {state}
    echo "MPI_ABORT was invoked on rank 0 in communicator MPI_COMM_WORLD"
    exit 1
fi
"""


@pytest.mark.liggghts
def test_a_run_whose_liggghts_never_read_the_deck_is_started_again(tmp_path, monkeypatch):
    """A process that exits before a line of the deck is logged (and with no ERROR line) is
    started again; a deck error is not (it would fail again the same way)."""
    real = engine.executable()
    fake = tmp_path / "liggghts-flaky"
    count = tmp_path / "count"
    fake.write_text(FLAKY_START.format(state=tmp_path / "died", count=count, real=real))
    fake.chmod(0o755)
    monkeypatch.setenv("POTATODEM_LIGGGHTS", str(fake))
    done = engine.run(tiny_deck(10), tmp_path / "run")
    assert done.returncode == 0 and (tmp_path / "run" / "out.txt").exists()
    assert count.read_text().split() == ["started"]  # once more, after the death
    with pytest.raises(EngineError, match="ERROR"):
        engine.run("units si\nnot_a_command\n", tmp_path / "bad")
    assert count.read_text().split() == ["started", "started"]  # the deck error: once
    # a session (one process serving several runs) whose process dies before its first deck
    (tmp_path / "died").unlink()
    engine.close_sessions()
    done = engine.run(tiny_deck(10), tmp_path / "in-session", reuse=4)
    assert done.returncode == 0 and (tmp_path / "in-session" / "out.txt").exists()
    assert count.read_text().split() == ["started"] * 3
    assert engine._SESSIONS.current.runs == 1 and engine._SESSIONS.current.alive  # a session's
    engine.close_sessions()
    # the same, its process already gone when the deck is written: the pipe breaks first
    (tmp_path / "died").unlink()
    engine._session(4).proc.wait()
    done = engine.run(tiny_deck(10), tmp_path / "dead-pipe", reuse=4)
    assert done.returncode == 0 and (tmp_path / "dead-pipe" / "out.txt").exists()
    assert count.read_text().split() == ["started"] * 4
    engine.close_sessions()


@pytest.mark.liggghts
def test_a_tiny_deck_runs_and_keeps_its_deck_inputs_log_and_outputs(tmp_path):
    run_dir = tmp_path / "run"
    result = engine.run(tiny_deck(10), run_dir, {"note.txt": "input file\n"})
    assert result.returncode == 0
    assert result.run_dir == run_dir
    assert (run_dir / "in.deck").read_text() == tiny_deck(10)
    assert (run_dir / "note.txt").read_text() == "input file\n"
    assert (run_dir / "out.txt").read_text().strip() == "value 2"
    assert "Loop time of" in (run_dir / "log.liggghts").read_text()
    assert "LIGGGHTS" in (run_dir / "screen.txt").read_text()
    assert result.loop_time_s > 0
    assert result.wall_time_s >= result.loop_time_s
    assert result.warnings == []


@pytest.mark.liggghts
def test_a_typo_in_a_deck_fails_with_liggghts_own_error_line_and_the_run_directory(tmp_path):
    run_dir = tmp_path / "typo"
    with pytest.raises(EngineError) as caught:
        engine.run("units si\nbogus_command 1\n", run_dir)
    message = str(caught.value)
    assert "ERROR: Unknown command: bogus_command 1" in message
    assert str(run_dir) in message
    assert (run_dir / "log.liggghts").exists()  # kept for the user to read


@pytest.mark.liggghts
def test_a_run_past_its_timeout_is_killed_and_says_so(tmp_path):
    with pytest.raises(EngineError, match=r"did not finish within 0\.5 s") as caught:
        engine.run(tiny_deck(2_000_000_000), tmp_path / "long", timeout_s=0.5)
    assert str(tmp_path / "long") in str(caught.value)


@pytest.mark.liggghts
def test_a_deliberate_quit_counts_as_success_only_with_its_stop_marker(tmp_path):
    deck = 'units si\nprint "potatodem: stop"\nquit\n'
    result = engine.run(deck, tmp_path / "stopped", stop_marker="potatodem: stop")
    assert result.returncode == 1
    with pytest.raises(EngineError, match="exit status 1, no ERROR line"):
        engine.run(deck, tmp_path / "unexpected")


# --------------------------------------------------------------------------- sessions
def _session_runs(tmp_path, decks, timeout_s=3600.0):
    """Each deck through :func:`engine.run` with a reused process: outcome or error."""
    outcomes = []
    for i, deck in enumerate(decks):
        try:
            outcomes.append(
                engine.run(
                    deck, tmp_path / f"run{i}", {"note.txt": f"run {i}\n"}, timeout_s, reuse=16
                )
            )
        except EngineError as exc:
            outcomes.append(exc)
    return outcomes


# an ``index`` variable keeps its first value when defined again: the session must delete it
BATCH_DECK = TINY_DECK.replace(
    "variable a equal 2\n", "variable once index VALUE\nvariable a equal v_once*2\n"
).replace("N_STEPS", "10")


@pytest.fixture
def fresh_sessions():
    engine.close_sessions()
    yield
    engine.close_sessions()


@pytest.mark.liggghts
def test_decks_in_one_process_each_keep_their_own_directory_log_screen_and_variables(
    tmp_path, fresh_sessions
):
    decks = [BATCH_DECK.replace("VALUE", str(v)) for v in (1, 2, 3)]
    outcomes = _session_runs(tmp_path, decks)
    assert len(engine._ALL_SESSIONS) == 1 and engine._ALL_SESSIONS[0].runs == 3
    for i, outcome in enumerate(outcomes):
        run_dir = tmp_path / f"run{i}"
        assert isinstance(outcome, engine.EngineRun), outcome
        # each deck sees its own value only because the variables of the one before it
        # were deleted
        assert (run_dir / "out.txt").read_text().split() == ["value", str(2 * (i + 1))]
        assert (run_dir / "in.deck").read_text() == decks[i]
        assert (run_dir / "note.txt").read_text() == f"run {i}\n"
        log = (run_dir / "log.liggghts").read_text()
        assert log.count("Loop time of") == 1 and f"variable once index {i + 1}" in log
        screen = (run_dir / "screen.txt").read_text()
        assert engine.SESSION_MARK not in screen and "Loop time of" in screen
        assert outcome.loop_time_s > 0 and outcome.wall_time_s >= outcome.loop_time_s


@pytest.mark.liggghts
def test_a_failing_deck_fails_alone_with_its_error_and_the_next_run_starts_anew(
    tmp_path, fresh_sessions
):
    outcomes = _session_runs(
        tmp_path, [tiny_deck(10), "units si\nbogus_command 1\n", tiny_deck(20)]
    )
    assert isinstance(outcomes[0], engine.EngineRun)
    assert isinstance(outcomes[2], engine.EngineRun)
    assert (tmp_path / "run2" / "out.txt").read_text().strip() == "value 2"
    assert isinstance(outcomes[1], EngineError)
    assert "ERROR: Unknown command: bogus_command 1" in str(outcomes[1])
    assert str(tmp_path / "run1") in str(outcomes[1])
    assert len(engine._ALL_SESSIONS) == 1  # the dead one replaced


@pytest.mark.liggghts
def test_a_run_past_its_timeout_in_a_reused_process_is_killed_and_the_next_one_runs(
    tmp_path, fresh_sessions
):
    outcomes = _session_runs(tmp_path, [tiny_deck(2_000_000_000), tiny_deck(10)], timeout_s=1.0)
    assert isinstance(outcomes[0], EngineError)
    assert "did not finish within 1 s" in str(outcomes[0])
    assert isinstance(outcomes[1], engine.EngineRun)


@pytest.mark.liggghts
def test_a_process_serves_at_most_reuse_runs(tmp_path, fresh_sessions):
    for i in range(3):
        engine.run(tiny_deck(5), tmp_path / f"r{i}", reuse=2)
    assert [s.runs for s in engine._ALL_SESSIONS] == [1]  # the first, after 2 runs, closed
    assert (tmp_path / "r2" / "out.txt").read_text().strip() == "value 2"


def test_only_runs_without_a_quit_and_with_a_plain_path_share_a_process(tmp_path):
    assert engine.batchable(tmp_path / "abc")
    assert not engine.batchable(tmp_path / "with space")
    assert not engine.batchable(tmp_path / "abc", stop_marker="potatodem: stop")


def test_liggghts_gets_a_single_process_mpi_unless_the_user_chose_one(monkeypatch):
    monkeypatch.setenv("OMPI_MCA_btl", "self,tcp")
    env = engine.child_environment()
    assert env["OMPI_MCA_btl"] == "self,tcp"
    assert env["OMPI_MCA_ess_singleton_isolated"] == "1"


# --------------------------------------------------------------------------- first bounce

G = 9.81


def drop_track(release_m=0.35, e=0.707, dt=0.002, contact_samples=3, rise_samples=None):
    """A sampled lowest-point track: free fall, a Hertz overlap, a parabola, a second contact.

    The rise is sampled so that its apex (e^2 of the release gap) falls on a sample.
    """
    t_fall = np.arange(0.0, 1.0, dt)
    gap_fall = release_m - 0.5 * G * t_fall**2
    n_fall = int(np.argmax(gap_fall <= 0.0))
    t, gap, vz = list(t_fall[:n_fall]), list(gap_fall[:n_fall]), list(-G * t_fall[:n_fall])
    for _ in range(contact_samples):
        t.append(t[-1] + dt)
        gap.append(-0.001)
        vz.append(0.0)
    v_up = e * math.sqrt(2 * G * release_m)
    apex_s = v_up / G
    n_half = int(round(apex_s / dt))
    tau = apex_s * np.arange(1, 2 * n_half + 3) / n_half  # past the second touchdown
    if rise_samples is not None:
        tau = tau[:rise_samples]
    start = t[-1]
    t += list(start + tau)
    gap += list(v_up * tau - 0.5 * G * tau**2)
    vz += list(v_up - G * tau)
    t, gap, vz = map(np.asarray, (t, gap, vz))
    return t, gap, vz, np.full(len(t), 2.5)


def test_a_350_mm_drop_with_e_0_707_rebounds_to_175_mm():
    t, gap, vz, spin = drop_track(0.35, 0.707)
    out = drop.first_bounce(t, gap, vz, spin)
    assert out["release_gap_mm"] == pytest.approx(350.0)
    assert out["rebound_height_mm"] == pytest.approx(0.707**2 * 350.0, rel=1e-9)
    assert out["apparent_restitution"] == pytest.approx(0.707, rel=1e-9)
    hit = int(np.argmax(gap <= 0))
    assert out["impact_time_s"] == t[hit]
    assert out["impact_speed_m_s"] == pytest.approx(math.sqrt(2 * G * 0.35), rel=0.01)
    assert out["rebound_speed_m_s"] < 0.707 * math.sqrt(2 * G * 0.35)
    assert out["apex_time_s"] > out["impact_time_s"]
    assert out["spin_after_impact_rad_s"] == 2.5
    assert out["n_samples"] == len(t)


def test_the_second_impact_does_not_count_as_the_rebound_apex():
    t, gap, vz, spin = drop_track(0.35, 0.707)
    assert (gap[-2:] <= 0).all()  # the record ends on the second contact
    gap = gap.copy()
    gap[-1] = 1.0  # a spurious spike after the second touchdown
    assert drop.first_bounce(t, gap, vz, spin)["rebound_height_mm"] == pytest.approx(
        0.707**2 * 350.0, rel=1e-9
    )


def test_a_record_that_ends_while_the_tuber_still_rises_is_refused():
    t, gap, vz, spin = drop_track(0.35, 0.707, rise_samples=20)  # apex is ~96 samples up
    with pytest.raises(EngineError, match="apex lies at the end of the record"):
        drop.first_bounce(t, gap, vz, spin)


def test_a_record_without_contact_is_refused():
    t, gap, vz, spin = drop_track(0.35, 0.707)
    n_fall = int(np.argmax(gap <= 0))
    with pytest.raises(EngineError, match="never reached the plate"):
        drop.first_bounce(t[:n_fall], gap[:n_fall], vz[:n_fall], spin[:n_fall])


def test_a_tuber_that_stays_on_the_plate_is_refused():
    t, gap, vz, spin = drop_track(0.35, 0.707)
    n_fall = int(np.argmax(gap <= 0))
    gap = np.where(np.arange(len(gap)) >= n_fall, -0.001, gap)
    with pytest.raises(EngineError, match="never left the plate"):
        drop.first_bounce(t, gap, vz, spin)
