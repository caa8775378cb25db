"""The vibratory hopper without LIGGGHTS runs: springs, the amplitude table, the bowl's
mesh, the outlet-crossing detector on a recorded LIGGGHTS output, recordings, the CLI."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from potatodem import geometry
from potatodem.datasets import bundled_root, load_dataset
from potatodem.errors import DatasetError, PotatodemError
from potatodem.experiments import hopper
from potatodem.presets import get_preset
from potatodem.workflows import hopper as workflow

FIXTURE = Path(__file__).parent / "fixtures" / "hopper"
BUNDLED = bundled_root() / "dutch15"


@pytest.fixture(scope="module")
def dutch15():
    return load_dataset("dutch15")


@pytest.fixture(scope="module")
def study_bowl() -> geometry.HopperShape:
    return hopper.HopperRig.from_dataset(load_dataset("dutch15"), get_preset("quick")).shape()


def copy_dataset(tmp_path: Path) -> Path:
    target = tmp_path / "mydata"
    shutil.copytree(BUNDLED, target)
    return target


# -- the main springs ----------------------------------------------------------------------


def test_the_springs_tie_the_torsion_to_the_vertical_amplitude():
    # z0 = r_A phi0 tan(phi_A): 0.4 mm at 200 mm and 20 deg is 5.495 mrad (0.3148 deg)
    phi0 = hopper.torsion_amplitude_rad(0.4e-3, 0.2, 20.0)
    assert phi0 == pytest.approx(0.4e-3 / (0.2 * math.tan(math.radians(20.0))), rel=1e-12)
    assert math.degrees(phi0) == pytest.approx(0.3148, abs=1e-4)
    assert hopper.vertical_amplitude_m(phi0, 0.2, 20.0) == pytest.approx(0.4e-3, rel=1e-12)
    # a steeper spring turns less for the same lift; a wider one too
    assert hopper.torsion_amplitude_rad(0.4e-3, 0.2, 30.0) < phi0
    assert hopper.torsion_amplitude_rad(0.4e-3, 0.3, 20.0) == pytest.approx(phi0 * 2 / 3)
    assert hopper.torsion_amplitude_rad(0.0, 0.2, 20.0) == 0.0


@pytest.mark.parametrize("args", [(0.4e-3, 0.0, 20.0), (0.4e-3, 0.2, 0.0), (-1e-4, 0.2, 20.0)])
def test_a_spring_value_out_of_range_is_one_line(args):
    with pytest.raises(PotatodemError) as err:
        hopper.torsion_amplitude_rad(*args)
    assert "\n" not in str(err.value) and "outside" in str(err.value)


def test_the_machine_number_at_50_hz():
    # Gamma = z0 (2 pi f)^2 / g: 0.1 mm at 50 Hz is about 1
    assert hopper.acceleration_ratio(1e-4, 50.0) == pytest.approx(1.006, abs=1e-3)


# -- the voltage -> amplitude table --------------------------------------------------------


def test_the_bundled_amplitude_table_is_a_labelled_line_through_the_origin(dutch15):
    table = workflow.read_amplitude_table(dutch15)
    assert table.status == "placeholder"
    assert any("PLACEHOLDER" in n for n in table.notes)
    assert dutch15.is_assumed("tests.hopper.amplitude_recording")
    ratio = table.z0_mm / table.voltage_v
    assert np.allclose(ratio, ratio[0])  # proportional to the voltage
    assert table.voltage_v[0] <= 110 and table.voltage_v[-1] >= 170  # covers the protocol
    assert table.phi0_deg is None  # the springs give the torsion


def test_the_amplitude_map_interpolates_between_rows(dutch15):
    table = workflow.read_amplitude_table(dutch15)
    rows = dict(zip(table.voltage_v, table.z0_mm, strict=True))
    assert table.z0_m(110) == pytest.approx(rows[110] / 1000)
    assert table.z0_m(115) == pytest.approx((rows[110] + rows[120]) / 2000)
    assert table.z0_m(table.voltage_v[-1]) == pytest.approx(table.z0_mm[-1] / 1000)


@pytest.mark.parametrize("voltage", [60.0, 250.0, float("nan")])
def test_a_voltage_outside_the_table_is_a_clear_error(dutch15, voltage):
    table = workflow.read_amplitude_table(dutch15)
    with pytest.raises(DatasetError) as err:
        table.z0_m(voltage)
    text = str(err.value)
    assert "hopper_amplitude.csv" in text and "voltage_v" in text and "outside" in text
    assert "\n" not in text


def test_a_measured_table_with_torsion_is_read_as_it_is(tmp_path):
    data = copy_dataset(tmp_path)
    (data / "recordings" / "hopper_amplitude.csv").write_text(
        "# measured with a laser vibrometer\n"
        "voltage_v,z0_mm,phi0_deg\n100,0.20,0.30\n200,0.60,0.50\n"
    )
    toml = data / "dataset.toml"
    toml.write_text(
        toml.read_text().replace(
            'amplitude_status = "placeholder"', 'amplitude_status = "measured"'
        )
    )
    ds = load_dataset(data)
    table = workflow.read_amplitude_table(ds)
    assert table.status == "measured"
    assert table.z0_m(150) == pytest.approx(0.40e-3)
    assert table.phi0_deg_at(150) == pytest.approx(0.40)
    campaign = workflow.HopperCampaign.build(
        ds, get_preset("smoke"), workflow.HopperProtocol.from_dataset(ds, get_preset("smoke"))
    )
    amp = campaign.amplitude(150)
    assert amp["phi0_deg"] == pytest.approx(0.40) and amp["phi0_source"] == "amplitude table"


@pytest.mark.parametrize(
    "body, needles",
    [
        ("voltage_v,z0_mm\n100,0.2\n100,0.3\n", ["line 3", "voltage_v", "increase"]),
        ("voltage_v,z0_mm\n100,0.2\n120,7\n", ["line 3", "z0_mm"]),
        ("voltage_v,z0\n100,0.2\n120,0.3\n", ["z0_mm"]),
        ("voltage_v,z0_mm\n100,0.2\n120,0.x\n", ["line 3", "z0_mm", "not a number"]),
    ],
)
def test_a_bad_amplitude_table_names_file_line_and_column(tmp_path, body, needles):
    data = copy_dataset(tmp_path)
    (data / "recordings" / "hopper_amplitude.csv").write_text(body)
    with pytest.raises(DatasetError) as err:
        workflow.read_amplitude_table(load_dataset(data))
    text = str(err.value)
    assert "hopper_amplitude.csv" in text and "\n" not in text
    for needle in needles:
        assert needle in text


# -- the bowl's mesh -------------------------------------------------------------------------


def test_the_study_bowl_is_500_by_240_mm_with_a_modest_mesh(study_bowl):
    b = study_bowl
    bowl = b.bowl()
    assert b.diameter_m == 0.5 and b.height_m == 0.24
    assert len(bowl.cells_dict["triangle"]) < 500  # every move/mesh fix costs per triangle
    wall = b.wall().points
    assert np.hypot(wall[:, 0], wall[:, 1]).max() == pytest.approx(
        0.25 / math.cos(math.pi / b.n_around)
    )
    assert wall[:, 2].max() == pytest.approx(0.24)
    assert geometry.stl_text(bowl).startswith("solid")
    again = geometry.read_stl(geometry.stl_text(bowl))
    assert len(again.cells_dict["triangle"]) == len(bowl.cells_dict["triangle"])


def test_floor_track_and_chute_face_up_and_the_wall_faces_the_axis(study_bowl):
    parts = study_bowl.parts()
    for name in ("floor", "track", "chute"):
        normals = geometry.triangle_normals(parts[name])
        upward = normals[:, 2] > 0.5
        if name == "chute":  # its side rails stand vertical
            assert upward.sum() == 2
            continue
        assert upward.all(), name
    wall = parts["wall"]
    normals = geometry.triangle_normals(wall)
    centres = wall.points[wall.cells_dict["triangle"]].mean(axis=1)
    assert (np.einsum("ij,ij->i", normals[:, :2], centres[:, :2]) < 0).all()
    # every wall face lies at the bowl's radius
    assert np.allclose(-np.einsum("ij,ij->i", normals, centres), 0.25)


def test_the_floor_meets_the_wall_without_a_gap(study_bowl):
    """Floor and wall as one cup: no open edge at the wall's foot (a watertight joint); the
    only open edges are the wall's top (and the notch's)."""
    cup = geometry.merge_meshes([study_bowl.floor(), study_bowl.wall()])
    open_edges = geometry.boundary_edges(cup)
    heights = np.array([[a[2], b[2]] for a, b in open_edges])
    assert open_edges and (heights > 0.1).all()
    floor_edges = geometry.boundary_edges(study_bowl.floor())
    assert all(a[2] == 0 and b[2] == 0 for a, b in floor_edges)  # its rim is the wall's foot


def test_the_track_climbs_from_the_floor_at_the_wall_to_its_end_by_the_pitch(study_bowl):
    b = study_bowl
    track = b.track().points
    radius = np.hypot(track[:, 0], track[:, 1])
    outer = track[np.isclose(radius, radius.max())]
    z = np.sort(outer[:, 2])
    assert z[0] == pytest.approx(0.0)  # a smooth entry: it starts on the floor at the wall
    assert z[-1] == pytest.approx(b.top_m)
    assert np.allclose(np.diff(z), b.track_pitch_m / b.n_around)  # constant pitch
    assert b.top_m <= 0.24 - 0.05 + b.track_pitch_m / b.n_around
    assert b.turns == pytest.approx(b.top_m / b.track_pitch_m)
    # the track's outer edge lies on the wall's faces: distance from the axis along the
    # face normal equals the bowl's radius
    normal_angle = (np.floor(np.arctan2(outer[:, 1], outer[:, 0]) / b.step_rad) + 0.5) * b.step_rad
    along = outer[:, 0] * np.cos(normal_angle) + outer[:, 1] * np.sin(normal_angle)
    assert np.allclose(along, 0.25, atol=1e-9)


def test_the_chute_leaves_through_a_notch_and_crosses_the_outlet_surface(study_bowl):
    b = study_bowl
    start, end, notch_top = b.notch
    chute = b.chute().points
    chute_floor = chute[chute[:, 2] <= b.top_m + 1e-9]
    radius = np.hypot(chute_floor[:, 0], chute_floor[:, 1])
    assert radius.max() > b.outlet_radius_m + 0.03  # it ends well outside the outlet surface
    # no wall face above the chute where it passes the wall
    wall = b.wall()
    tri = wall.points[wall.cells_dict["triangle"]]
    centre_az = np.arctan2(tri[:, :, 1].mean(axis=1), tri[:, :, 0].mean(axis=1))
    offset = (centre_az - start) % (2 * np.pi)
    over_notch = offset < end - start
    assert over_notch.any()
    assert tri[over_notch][:, :, 2].max() == pytest.approx(notch_top)
    # where the chute passes over the wall it runs above the lowered wall's top
    rv = b.radius_m / math.cos(b.step_rad / 2)
    lateral = [b.inner_radius_m / math.cos(b.step_rad / 2), rv]
    samples = np.array(
        [b.chute_point(s, r) for s in np.linspace(0, b.chute_length_m, 400) for r in lateral]
    )
    at_wall = np.hypot(samples[:, 0], samples[:, 1]) <= rv
    assert at_wall.any() and (samples[at_wall][:, 2] > notch_top).all()
    assert tri[~over_notch][:, :, 2].max() == pytest.approx(0.24)
    # the outlet surface: a closed ring outside the wall, normals outward
    outlet = b.outlet(-0.02, 0.4)
    normals = geometry.triangle_normals(outlet)
    centres = outlet.points[outlet.cells_dict["triangle"]].mean(axis=1)
    assert (np.einsum("ij,ij->i", normals[:, :2], centres[:, :2]) > 0).all()
    assert np.allclose(np.einsum("ij,ij->i", normals, centres), b.outlet_radius_m)
    edges = geometry.boundary_edges(outlet)  # open only at its top and bottom
    assert len(edges) == 2 * b.n_around
    assert all(a[2] == e[2] and a[2] in (-0.02, 0.4) for a, e in edges)


def test_pitch_and_inclination_come_from_the_dataset_and_are_labelled(tmp_path, dutch15):
    for key in (
        "track_pitch_mm",
        "bottom_inclination_deg",
        "spring_radius_mm",
        "spring_angle_deg",
        "flow_window",
    ):
        assert dutch15.is_assumed(f"tests.hopper.{key}"), key
    data = copy_dataset(tmp_path)
    toml = data / "dataset.toml"
    toml.write_text(
        toml.read_text()
        .replace("track_pitch_mm = 100", "track_pitch_mm = 120")
        .replace("bottom_inclination_deg = 10", "bottom_inclination_deg = 15")
    )
    rig = hopper.HopperRig.from_dataset(load_dataset(data), get_preset("quick"))
    assert rig.track_pitch_m == pytest.approx(0.12) and rig.bottom_inclination_deg == 15
    assert rig.shape().apex_m == pytest.approx(
        0.25 / math.cos(math.pi / 36) * math.tan(math.radians(15))
    )


def test_a_bowl_too_small_for_its_track_is_one_line(tmp_path):
    data = copy_dataset(tmp_path)
    toml = data / "dataset.toml"
    toml.write_text(toml.read_text().replace("track_width_mm = 60", "track_width_mm = 240"))
    with pytest.raises(PotatodemError) as err:
        hopper.HopperRig.from_dataset(load_dataset(data), get_preset("quick"))
    assert "tests.hopper" in str(err.value) and "\n" not in str(err.value)


def test_the_clumps_are_loaded_where_no_track_turn_overhangs(dutch15):
    preset = get_preset("smoke")
    rig = hopper.HopperRig.from_dataset(dutch15, preset)
    mix = workflow.hopper_mix(dutch15, preset)
    from potatodem.materials import card_from_dataset

    spec = hopper.hopper_spec(card_from_dataset(dutch15), mix, rig, preset, 3e-4, 3, 1.0, "t")
    radius = float(re.search(r"region fill cylinder z 0 0 (\S+)", spec.deck).group(1))
    assert radius + mix.max_bounding_radius_m() < rig.shape().inner_radius_m
    # both motions in phase: created one after the other, no run between them
    wig = spec.deck.index("fix  wig all move/mesh mesh bowl wiggle")
    rig_fix = spec.deck.index("fix  rig all move/mesh mesh bowl riggle origin 0 0 0 axis 0 0 1")
    assert wig < rig_fix and "run" not in spec.deck[wig:rig_fix]
    assert re.search(r"riggle .* period 0\.02 amplitude 0\.2\d+", spec.deck)  # degrees, > 0
    assert spec.parameters["phi0_deg"] == pytest.approx(rig.torsion_deg(3e-4))


# -- the outlet-crossing detector on a recorded LIGGGHTS output ------------------------------


@pytest.fixture(scope="module")
def recorded():
    table = hopper.read_discharge(FIXTURE)
    crossings = hopper.read_crossings(FIXTURE / "crossings.txt")
    crossings.columns = ["id", "t_s", "diameter_m", "x", "y", "z", "u", "v", "w"]
    log = (FIXTURE / "log.liggghts").read_text()
    start = float(re.search(r"PHASE vibrate (\S+)", log).group(1))
    return table, crossings, start


def test_the_count_of_a_recorded_discharge_steps_by_whole_bodies(recorded):
    table, _, _ = recorded
    count = table["count"].to_numpy()
    assert count[0] == 0 and count[-1] == pytest.approx(3.0, abs=1e-9)
    assert (np.diff(count) >= -1e-12).all()
    # each sphere carries its share of the body: between crossings the count rests on
    # whole numbers, a fraction only while a clump is part-way through
    whole = np.isclose(count, np.round(count), atol=1e-9)
    assert whole.mean() > 0.9
    for k in (1, 2, 3):
        assert np.isclose(count, k, atol=1e-9).sum() > 10


def test_the_detector_finds_each_body_when_its_last_sphere_crossed(recorded):
    """The cumulative count (discharge.txt) against an independent record of the same run:
    the crossing time of every sphere (crossings.txt). A body has passed when its last
    sphere crossed; the detector must say so within one record interval."""
    table, crossings, start = recorded
    per_clump = 6
    body = (crossings["id"] - 1) // per_clump
    assert (body.value_counts() == per_clump).all()  # a clump's spheres have consecutive ids
    last_sphere = np.sort(crossings.groupby(body)["t_s"].max().to_numpy()) - start
    detected = hopper.crossing_times(table["t_s"], table["count"])
    assert len(detected) == 3
    record = 0.010006668298316436
    # crossings.txt rounds times to 4 significant digits
    assert np.allclose(detected, last_sphere, atol=record + 0.006)
    t_d = hopper.discharge_time(table["t_s"], table["count"], 3)
    assert t_d == pytest.approx(detected[-1]) and 18.0 < t_d < 19.0
    assert math.isnan(hopper.discharge_time(table["t_s"], table["count"], 4))  # never reached


def test_the_extractor_reads_the_recorded_run(recorded):
    obs = hopper.extract(FIXTURE)
    assert obs["complete"] and obs["n_loaded"] == 3 and obs["n_passed"] == pytest.approx(3)
    assert obs["discharge_time_s"] == pytest.approx(
        hopper.discharge_time(recorded[0]["t_s"], recorded[0]["count"], 3)
    )
    assert obs["load_kg"] == pytest.approx(recorded[0]["mass_kg"].iloc[-1])
    assert obs["mass_flow_kg_s"] > 0
    assert obs["highest_sphere_m"] >= obs["track_top_m"]  # they climbed to the track's end
    assert obs["n_over_rim"] == 0  # every sphere crossed where the chute leaves


def test_the_mass_flow_is_the_mean_rate_over_the_stated_window():
    t = np.linspace(0.0, 10.0, 1001)
    mass = np.clip(0.05 * (t - 2.0), 0.0, 0.4)  # 50 g/s from 2 s until 0.4 kg are through
    flow = hopper.mass_flow_rate(t, mass, 0.4, (0.2, 0.8))
    assert flow["rate_kg_s"] == pytest.approx(0.05, rel=1e-9)
    assert flow["t_start_s"] == pytest.approx(2.0 + 0.08 / 0.05)
    whole = hopper.mass_flow_rate(t, mass, 0.4, (0.0, 1.0))  # the stopwatch: load / time
    assert whole["rate_kg_s"] == pytest.approx(0.4 / 10.0)
    assert math.isnan(hopper.mass_flow_rate(t, mass, 0.8, (0.2, 0.8))["rate_kg_s"])
    with pytest.raises(PotatodemError):
        hopper.mass_flow_rate(t, mass, 0.4, (0.8, 0.2))


# -- recordings: the template, replicate rows, cumulative curves -------------------------------


def test_the_template_recording_has_nothing_to_compare(dutch15):
    assert workflow.measured_observables(dutch15, (0.2, 0.8)) == {}


def test_replicate_rows_give_mean_sd_and_n_per_voltage(tmp_path):
    data = copy_dataset(tmp_path)
    (data / "recordings" / "hopper.csv").write_text(
        "voltage_v,test,tubers,discharge_time_s,mass_kg\n"
        "110,discharge,60,40.1,\n110,discharge,60,41.9,\n170,discharge,60,20.0,\n"
        "110,mass_flow,120,50.0,2.5\n110,mass_flow,120,40.0,2.4\n"
    )
    toml = data / "dataset.toml"
    toml.write_text(
        toml.read_text().replace(
            'status = "template"\n', 'status = "measured"\noptional_columns = ["mass_kg"]\n', 1
        )
    )
    measured = workflow.measured_observables(load_dataset(data), (0.2, 0.8))
    d = measured["discharge"]
    assert d[110.0]["mean"] == pytest.approx(41.0) and d[110.0]["n"] == 2
    assert d[110.0]["sd"] == pytest.approx(np.std([40.1, 41.9], ddof=1))
    assert d[170.0]["sd"] is None
    f = measured["mass_flow"][110.0]
    assert f["mean"] == pytest.approx((2.5 / 50 + 2.4 / 40) / 2) and f["whole_load"]


def test_a_cumulative_recording_is_read_like_a_simulated_curve(tmp_path, recorded):
    table = recorded[0]
    data = copy_dataset(tmp_path)
    rows = pd.DataFrame(
        {
            "voltage_v": 170,
            "trial_id": "a",
            "t_s": table["t_s"].round(4),
            "count": np.floor(table["count"] + 1e-6).astype(int),
            "mass_kg": table["mass_kg"],
        }
    )
    (data / "recordings" / "hopper.csv").write_text(rows.to_csv(index=False))
    toml = data / "dataset.toml"
    toml.write_text(toml.read_text().replace('status = "template"\n', 'status = "measured"\n', 1))
    measured = workflow.measured_observables(load_dataset(data), (0.2, 0.8))
    obs = hopper.extract(FIXTURE)
    assert measured["discharge"][170.0]["mean"] == pytest.approx(obs["discharge_time_s"], abs=0.02)
    assert measured["mass_flow"][170.0]["mean"] == pytest.approx(obs["mass_flow_kg_s"], rel=0.05)


def test_a_bad_test_name_in_the_recording_names_its_line(tmp_path):
    data = copy_dataset(tmp_path)
    csv = data / "recordings" / "hopper.csv"
    text = csv.read_text().replace("130,discharge,60", "130,dischrage,60")
    csv.write_text(text)
    line = text.splitlines().index("130,dischrage,60,,,,,5") + 1
    with pytest.raises(DatasetError) as err:
        workflow.measured_observables(load_dataset(data), (0.2, 0.8))
    assert f"line {line}" in str(err.value) and "test" in str(err.value)


# -- the protocol and the presets --------------------------------------------------------------


def test_the_quick_protocol_says_how_it_departs_from_the_study(dutch15):
    protocol = workflow.HopperProtocol.from_dataset(dutch15, get_preset("quick"))
    assert protocol.voltages_v == (110, 120, 130, 140, 150, 160, 170)
    assert (protocol.discharge_tubers, protocol.flow_tubers) == (20, 40)
    assert protocol.replicates == 5 and protocol.simulated_s == 60
    text = " ".join(protocol.scaled)
    assert "the study: 60 and 120" in text and "same runs" not in text
    paper = workflow.HopperProtocol.from_dataset(dutch15, get_preset("paper"))
    assert (paper.discharge_tubers, paper.flow_tubers, paper.replicates) == (60, 120, 5)
    assert paper.simulated_s == 60 and paper.scaled == ()
    custom = workflow.HopperProtocol.from_dataset(
        dutch15, get_preset("paper"), voltages=[120, 160], tubers=30
    )
    assert custom.voltages_v == (120, 160) and custom.tubers("mass_flow") == 30


def test_equal_tuber_counts_share_the_runs_of_both_tests(dutch15):
    preset = get_preset("smoke")
    protocol = workflow.HopperProtocol.from_dataset(dutch15, preset)
    specs = workflow.HopperCampaign.build(dutch15, preset, protocol).specs()
    keys = {s.key() for _, _, _, s in specs}
    assert len(specs) == 2 * len(keys)


def test_the_cost_is_estimated_before_any_run(dutch15, tmp_path):
    from potatodem.campaign import RunStore

    preset = get_preset("quick")
    protocol = workflow.HopperProtocol.from_dataset(dutch15, preset)
    specs = workflow.HopperCampaign.build(dutch15, preset, protocol).specs()
    cost = workflow.cost_estimate(RunStore(tmp_path / "runs"), specs)
    # 7 voltages x 5 replicates x 2 tests (20 and 40 tubers: separate runs)
    assert cost["to_run"] == cost["runs"] == 70 and cost["reused"] == 0
    # every run is bounded by its time limit: at least 60 s simulated at ~1e-4 s a step
    assert cost["at_most_core_s"] > 70 * 60 / 1e-4 * hopper.step_cost_s(100, 300)
    assert 0.1 < cost["per_simulated_second_s"] < 20


# -- the command line ------------------------------------------------------------------------


def test_bad_voltages_are_one_line_with_exit_code_2(tmp_path):
    from test_cli import assert_one_line_error, potatodem

    proc = potatodem(
        "validate",
        "hopper",
        "--preset",
        "smoke",
        "--voltages",
        "110,abc",
        "--out",
        str(tmp_path),
        "--runs",
        str(tmp_path / "runs"),
        "--quiet",
    )
    assert_one_line_error(proc, "--voltages", "abc")
    proc = potatodem(
        "validate",
        "hopper",
        "--preset",
        "smoke",
        "--voltages",
        "110,250",
        "--out",
        str(tmp_path),
        "--runs",
        str(tmp_path / "runs"),
        "--quiet",
    )
    assert_one_line_error(proc, "hopper_amplitude.csv", "250 V", "voltage_v")
    assert not (tmp_path / "runs").exists()  # refused before any run


def test_hopper_show_renders_the_bowl_with_its_track(tmp_path):
    from test_cli import potatodem

    proc = potatodem("hopper", "show", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    png = tmp_path / "hopper" / "hopper.png"
    assert png.is_file() and (tmp_path / "hopper" / "bowl.stl").read_text().startswith("solid")
    import matplotlib.image as mpimg

    image = mpimg.imread(png)[:, :, :3]
    red = (image[:, :, 0] > 0.6) & (image[:, :, 1] < 0.3) & (image[:, :, 2] < 0.3)
    assert red.mean() > 0.01  # the track is drawn red and visible
    assert "triangles" in proc.stdout
