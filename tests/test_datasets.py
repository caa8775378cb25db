"""The dataset loader, read against the study: its numbers, and every way a file can be wrong."""

from __future__ import annotations

import math
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
from potatodem.datasets import (
    bundled_root,
    load_dataset,
    read_recording,
    resolve_dataset_path,
)
from potatodem.errors import DatasetError, PotatodemError


@pytest.fixture(scope="module")
def dutch15():
    return load_dataset("dutch15")


@pytest.fixture
def copy_of_dutch15(tmp_path) -> Path:
    """A private copy of the bundled dataset, to break on purpose."""
    root = tmp_path / "dutch15"
    shutil.copytree(bundled_root() / "dutch15", root)
    return root


def line_of(path: Path, text: str) -> int:
    """1-based line number of the first line of ``path`` containing ``text``."""
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if text in line:
            return number
    raise AssertionError(f"{text!r} not in {path}")


def replace_in(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


# --------------------------------------------------------------------------- the study's numbers


def test_bundled_datasets_are_found_beside_the_package():
    assert (bundled_root() / "dutch15" / "dataset.toml").is_file()
    assert resolve_dataset_path("dutch15") == bundled_root() / "dutch15"


def test_a_350_mm_drop_rebounds_175_plus_minus_4_8_mm_over_5_repeats(dutch15):
    drops = dutch15.recording("drop").summary(["release_height_mm"], ["rebound_height_mm"])
    at_350 = drops.set_index("release_height_mm").loc[350]
    assert at_350["rebound_height_mm_mean"] == 175
    assert at_350["rebound_height_mm_sd"] == 4.8
    assert at_350["n"] == 5
    assert dutch15.get("tests.drop.calibration_height_mm") == 350


def test_drop_restitution_sqrt_hb_over_ha_is_0_694_0_707_0_710(dutch15):
    drops = dutch15.recording("drop").table
    e = np.sqrt(drops["rebound_height_mm_mean"] / drops["release_height_mm"])
    np.testing.assert_allclose(e, [0.694, 0.707, 0.710], atol=0.0015)


def test_pendulum_rises_give_tuber_tuber_restitution_0_781_0_776_0_787(dutch15):
    rises = dutch15.recording("pendulum").summary(
        ["release_height_mm"], ["h2_rise_mm", "h1_rise_mm"]
    )
    h0, h2, h1 = (rises[c] for c in ("release_height_mm", "h2_rise_mm_mean", "h1_rise_mm_mean"))
    e = (np.sqrt(h2) - np.sqrt(h1)) / np.sqrt(h0)
    np.testing.assert_allclose(e, [0.781, 0.776, 0.787], atol=0.001)
    assert list(rises["n"]) == [5, 5, 5]


def test_incline_gives_mu_s_0_445_and_mu_r_0_269_with_unknown_spread(dutch15):
    incline = dutch15.recording("incline").summary(["mode"], ["friction_coefficient"])
    by_mode = incline.set_index("mode")
    assert by_mode.loc["sliding", "friction_coefficient_mean"] == 0.445
    assert by_mode.loc["rolling", "friction_coefficient_mean"] == 0.269
    assert incline["friction_coefficient_sd"].isna().all()
    assert list(incline["n"]) == [10, 10]


def test_angle_of_repose_is_26_7_deg_over_10_repeats(dutch15):
    repose = dutch15.recording("repose").summary([], ["angle_of_repose_deg"])
    assert repose.loc[0, "angle_of_repose_deg_mean"] == 26.7
    assert repose.loc[0, "n"] == 10


def test_13_single_31_double_56_triple_cut_tubers_make_100(dutch15):
    classes = dutch15.recording("specimen_classes").table
    assert dict(zip(classes["cut_faces"], classes["count"], strict=True)) == {1: 13, 2: 31, 3: 56}
    assert classes["count"].sum() == 100


def test_hopper_recording_is_an_empty_template_for_110_to_170_v(dutch15):
    hopper = dutch15.recording("hopper")
    assert dutch15.get("tests.hopper.status") == "template"
    assert any("TEMPLATE" in note for note in hopper.notes)
    table = hopper.table
    assert sorted(set(table["voltage_v"])) == list(range(110, 171, 10))
    assert dict(zip(table["test"], table["tubers"], strict=True)) == {
        "discharge": 60,
        "mass_flow": 120,
    }
    assert table["discharge_time_s_mean"].isna().all()
    assert table["mass_flow_kg_s_mean"].isna().all()


def test_material_card_values_and_what_is_assumed(dutch15):
    assert dutch15.get("material.potato.density_kg_m3") == 1200
    assert dutch15.get("material.potato.shear_modulus_pa") == 1.34e6
    assert dutch15.get("contact.potato_steel_restitution") == 0.707
    assert dutch15.is_assumed("material.steel.youngs_modulus_pa")
    assert dutch15.is_assumed("specimens.single_cut_normal.thickness_mm")
    assert not dutch15.is_assumed("material.potato.density_kg_m3")
    assert dutch15.get("material.potato.density_sd_kg_m3", None) is None  # in the schema
    with pytest.raises(PotatodemError, match="not in potatodem.schema"):
        dutch15.get("material.potato.nonexistent_mm", None)


def test_recordings_carry_their_provenance_notes(dutch15):
    assert any("100 frames/s" in note for note in dutch15.recording("drop").notes)
    assert dutch15.recording("drop").grain == "summary"


def test_replicate_rows_are_summarised_per_condition(tmp_path):
    path = tmp_path / "drop_trials.csv"
    path.write_text(
        "# five drops at 300 mm, three at 350 mm\n"
        "trial_id,release_height_mm,rebound_height_mm\n"
        "a,300,140\nb,300,145\nc,300,147\nd,300,142\ne,300,146\n"
        "f,350,170\ng,350,176\nh,350,179\n"
    )
    recording = read_recording(path, "drop")
    assert recording.grain == "replicate"
    summary = recording.summary(["release_height_mm"], ["rebound_height_mm"])
    assert list(summary.columns) == [
        "release_height_mm",
        "rebound_height_mm_mean",
        "rebound_height_mm_sd",
        "n",
    ]
    at_300 = [140, 145, 147, 142, 146]
    assert summary.loc[0, "rebound_height_mm_mean"] == pytest.approx(np.mean(at_300))
    assert summary.loc[0, "rebound_height_mm_sd"] == pytest.approx(np.std(at_300, ddof=1))
    assert list(summary["n"]) == [5, 3]
    assert summary.loc[1, "rebound_height_mm_mean"] == pytest.approx(175)


# --------------------------------------------------------------------------- malformed recordings

DROP_HEADER = "release_height_mm,rebound_height_mm_mean,rebound_height_mm_sd,n"


def write_drop(root: Path, *rows: str, header: str = DROP_HEADER) -> Path:
    """Replace the copy's drop.csv: two comment lines (1-2), header (3), rows from line 4."""
    path = root / "recordings" / "drop.csv"
    path.write_text("# a broken drop recording\n# for a test\n" + "\n".join([header, *rows]) + "\n")
    return path


@pytest.mark.parametrize(
    ("rows", "header", "line", "column", "says"),
    [
        (["300,144,3.3,5", "350,abc,4.8,5"], DROP_HEADER, 5, "rebound_height_mm_mean", "number"),
        (["300,inf,3.3,5"], DROP_HEADER, 4, "rebound_height_mm_mean", "finite"),
        (["300,144,nan,5"], DROP_HEADER, 4, "rebound_height_mm_sd", "finite"),
        (["300,144,3.3,5", "350,175,-4.8,5"], DROP_HEADER, 5, "rebound_height_mm_sd", "negative"),
        (["300,144,3.3,0"], DROP_HEADER, 4, "n", ">= 1"),
        (["300,144,3.3,2.5"], DROP_HEADER, 4, "n", "whole number"),
        (["300,144,3.3,5", "350,175"], DROP_HEADER, 5, "rebound_height_mm_sd", "fields"),
        (["300,,3.3,5"], DROP_HEADER, 4, "rebound_height_mm_mean", "empty"),
        (
            ["300,144,5"],
            "release_height_mm,rebound_height_mm_mean,n",
            3,
            "rebound_height_mm_mean",
            "rebound_height_mm_sd",
        ),
    ],
    ids=[
        "non-numeric",
        "infinite",
        "nan",
        "negative-sd",
        "n-zero",
        "n-fractional",
        "ragged",
        "empty-mean",
        "mean-without-sd",
    ],
)
def test_a_malformed_recording_names_file_line_and_column(
    copy_of_dutch15, rows, header, line, column, says
):
    path = write_drop(copy_of_dutch15, *rows, header=header)
    with pytest.raises(DatasetError) as caught:
        load_dataset(copy_of_dutch15)
    error = caught.value
    assert (error.path, error.line, error.column) == (path, line, column)
    message = str(error)
    assert message.startswith(f"{path}: line {line}, column '{column}': ")
    assert says in message
    assert "\n" not in message


def test_a_row_with_too_many_fields_names_its_line(copy_of_dutch15):
    path = write_drop(copy_of_dutch15, "300,144,3.3,5,7")
    with pytest.raises(DatasetError, match=r"line 4: row has 5 fields") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.path == path


def test_an_empty_sd_cell_means_unknown_spread(copy_of_dutch15):
    write_drop(copy_of_dutch15, "300,144,,5")
    assert math.isnan(
        load_dataset(copy_of_dutch15).recording("drop").table.loc[0, "rebound_height_mm_sd"]
    )


def test_a_missing_recording_file_names_the_dataset_toml_line(copy_of_dutch15):
    toml = copy_of_dutch15 / "dataset.toml"
    (copy_of_dutch15 / "recordings" / "repose.csv").unlink()
    with pytest.raises(DatasetError, match="not found") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.path == toml
    assert caught.value.line == line_of(toml, 'recording = "recordings/repose.csv"')


def test_a_recording_outside_the_dataset_is_refused(copy_of_dutch15):
    toml = copy_of_dutch15 / "dataset.toml"
    replace_in(toml, '"recordings/repose.csv"', '"../../etc/passwd"')
    with pytest.raises(DatasetError, match="inside the dataset") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.line == line_of(toml, "etc/passwd")


# --------------------------------------------------------------------------- malformed dataset.toml


def test_a_directory_without_dataset_toml_is_refused(tmp_path):
    with pytest.raises(DatasetError, match="dataset.toml") as caught:
        load_dataset(tmp_path)
    assert caught.value.path == tmp_path / "dataset.toml"


def test_an_unknown_dataset_name_lists_the_bundled_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(DatasetError, match="bundled: dutch15"):
        resolve_dataset_path("dutch16")


def test_a_toml_syntax_error_reports_tomllib_line(copy_of_dutch15):
    toml = copy_of_dutch15 / "dataset.toml"
    replace_in(toml, "poisson_ratio = 0.35", "poisson_ratio 0.35")
    with pytest.raises(DatasetError, match="TOML syntax error") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.line == line_of(toml, "poisson_ratio 0.35")


def test_a_dataset_without_a_name_is_refused(copy_of_dutch15):
    toml = copy_of_dutch15 / "dataset.toml"
    replace_in(toml, 'name = "dutch15"\n', "")
    with pytest.raises(DatasetError, match="dataset.name") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.line == line_of(toml, "[dataset]")


@pytest.mark.parametrize(
    "name",
    [r"dutch15\nshell touch /tmp/x", r"dutch15\n", "dutch 15", "../dutch15", ""],
    ids=["newline-shell", "trailing-newline", "space", "path", "empty"],
)
def test_a_name_unsafe_for_files_and_decks_is_refused(copy_of_dutch15, name):
    toml = copy_of_dutch15 / "dataset.toml"
    replace_in(toml, 'name = "dutch15"', f'name = "{name}"')
    with pytest.raises(DatasetError, match="letters, digits") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.line == line_of(toml, "name = ")
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    ("old", "new", "says"),
    [
        ("poisson_ratio = 0.35", "poisson_ratio = 0.5", "in [0, 0.5)"),
        ("potato_steel_restitution = 0.707", "potato_steel_restitution = 1.2", "in (0, 1]"),
        ("potato_potato_friction = 0.453", "potato_potato_friction = -0.1", ">= 0"),
        ("density_kg_m3 = 1200", 'density_kg_m3 = "heavy"', "must be a number"),
        ("density_kg_m3 = 1200", "density_kg_m3 = nan", "finite"),
        ("density_kg_m3 = 1200", "density_kg_m3 = 1250", "outside"),
        ("shear_modulus_pa = 1.34e6", "shear_modulus_pa = -1.34e6", "> 0"),
        ("moisture_wet_basis_pct = 83.83", "moisture_wet_basis_pct = 183.83", "in [0, 100]"),
        ("restitution_sweep = [0.684, 0.726]", "restitution_sweep = [0.684, true]", "number"),
        ("frequency_range_hz = [40, 100]", "frequency_range_hz = [100, 40]", "low <= high"),
    ],
    ids=[
        "poisson",
        "restitution",
        "friction",
        "text",
        "nan",
        "outside-range",
        "negative-modulus",
        "pct",
        "bool-in-list",
        "reversed-range",
    ],
)
def test_an_impossible_material_value_names_its_key_and_line(copy_of_dutch15, old, new, says):
    toml = copy_of_dutch15 / "dataset.toml"
    replace_in(toml, old, new)
    with pytest.raises(DatasetError) as caught:
        load_dataset(copy_of_dutch15)
    key = new.split(" = ")[0]
    assert caught.value.path == toml
    assert caught.value.line == line_of(toml, new)
    assert key in str(caught.value) and says in str(caught.value)


def test_an_assumption_about_nothing_is_refused(copy_of_dutch15):
    toml = copy_of_dutch15 / "dataset.toml"
    replace_in(toml, '"material.steel.poisson_ratio" =', '"material.steel.poisson" =')
    with pytest.raises(DatasetError, match="material.steel.poisson' points at no value") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.line == line_of(toml, '"material.steel.poisson" =')


def test_a_missing_required_key_names_dataset_toml_and_the_key(copy_of_dutch15):
    toml = copy_of_dutch15 / "dataset.toml"
    replace_in(toml, "angle_resolution_deg = 0.1 ", "# angle_resolution_deg = 0.1 ")
    replace_in(
        toml, '"tests.incline.angle_resolution_deg" =', '# "tests.incline.angle_resolution_deg" ='
    )
    dataset = load_dataset(copy_of_dutch15)
    key = "tests.incline.angle_resolution_deg"
    with pytest.raises(DatasetError, match=f"missing required key '{key}'") as e:
        dataset.get(key)
    assert e.value.path.name == "dataset.toml"
    assert e.value.line == line_of(toml, "[tests.incline]")


def test_a_missing_key_with_a_schema_default_gives_the_default(dutch15):
    assert dutch15.get("tests.drop.rotation") == "free"
    assert dutch15.get("tests.incline.rotation") == "locked"
    assert dutch15.get("tests.drop.tracked_point") == "centroid"
    assert dutch15.get("tests.drop.rotation", "locked") == "locked"  # the caller's default


def test_asking_for_a_test_without_recording_is_an_error(dutch15):
    with pytest.raises(DatasetError, match="no recording for test 'shear'"):
        dutch15.recording("shear")


def test_dataset_error_is_one_line_and_survives_pickling():
    error = DatasetError("drop.csv", "bad\nvalue", line=4, column="n")
    assert isinstance(error, PotatodemError)
    assert str(error) == "drop.csv: line 4, column 'n': bad\\nvalue"
    assert str(pickle.loads(pickle.dumps(error))) == str(error)
    assert str(DatasetError("dataset.toml", "oops")) == "dataset.toml: oops"


def test_a_toml_file_cut_short_points_at_its_last_line(copy_of_dutch15):
    toml = copy_of_dutch15 / "dataset.toml"
    toml.write_text(toml.read_text() + "extra_mm = [1,\n")
    with pytest.raises(DatasetError, match="end of file") as caught:
        load_dataset(copy_of_dutch15)
    assert caught.value.line == len(toml.read_text().splitlines())
