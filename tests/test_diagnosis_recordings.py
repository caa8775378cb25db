"""Replicate-level drop recordings: read, checked, turned into observations; bad files get
one line naming the file, line and column (exit code 2 at the command line)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from potatodem.datasets import load_dataset
from potatodem.diagnosis.recordings import load_drop
from potatodem.errors import DatasetError
from test_cli import assert_one_line_error, copy_dataset, potatodem
from test_diagnosis_drop import drop_track

TRIALS = "trial_id,order,elapsed_min,release_height_mm,face,mass_g\n"


def write_tracked(tmp_path, heights=(300, 300, 500, 500), trials_header=TRIALS, tracks_rows=None):
    root = copy_dataset(tmp_path)
    rec = root / "recordings"
    rows, tracks = [], []
    for i, h in enumerate(heights):
        tid = f"T{i + 1}"
        rows.append(f"{tid},{i + 1},{3 * i},{h},skin,45.0")
        t, z = drop_track(h0=h / 1000, e=0.7, noise=2e-4, seed=i)
        tracks.append(pd.DataFrame({"trial_id": tid, "t_s": t, "z_mm": z * 1000}))
    (rec / "drop_trials.csv").write_text(trials_header + "\n".join(rows) + "\n")
    table = pd.concat(tracks)
    (rec / "drop_tracks.csv").write_text(tracks_rows or table.to_csv(index=False))
    toml = (root / "dataset.toml").read_text()
    toml = toml.replace(
        'recording = "recordings/drop.csv"\n',
        'recording = "recordings/drop.csv"\ntrials = "recordings/drop_trials.csv"\n'
        'tracks = "recordings/drop_tracks.csv"\n',
        1,
    )
    (root / "dataset.toml").write_text(toml)
    return root


def test_tracked_drops_become_observations(tmp_path):
    obs = load_drop(load_dataset(write_tracked(tmp_path)))
    assert obs.level == "tracks" and len(obs.table) == 4
    assert np.allclose(obs.table["ratio"], 0.7, atol=0.01)
    assert np.allclose(obs.table["acceleration"], 1.0, atol=0.01)
    assert np.allclose(obs.table["drop"], 1.0, atol=0.01)
    assert set(obs.sigma) == {"ratio", "speed", "acceleration", "drop", "rebound"}


def test_the_bundled_dataset_falls_back_to_its_summary_rows():
    obs = load_drop(load_dataset("dutch15"))
    assert obs.level == "summary"
    assert list(obs.table["release_height_mm"]) == [300, 350, 400]
    assert obs.components == ("rebound",)


def test_a_missing_trials_column_names_file_and_column(tmp_path):
    root = write_tracked(tmp_path, trials_header=TRIALS.replace(",mass_g", ",weight_g"))
    with pytest.raises(DatasetError) as err:
        load_drop(load_dataset(root))
    assert "drop_trials.csv" in str(err.value) and "'mass_g'" in str(err.value)


def test_a_trial_without_track_rows_is_named(tmp_path):
    root = write_tracked(tmp_path)
    path = root / "recordings" / "drop_tracks.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(line for line in lines if not line.startswith("T4,")) + "\n")
    with pytest.raises(DatasetError, match="no track rows for trial 'T4'"):
        load_drop(load_dataset(root))


def _cut_tracks(root, trials, frames=5):
    """Keep only the first ``frames`` rows of each of ``trials``' tracks."""
    path = root / "recordings" / "drop_tracks.csv"
    lines = path.read_text().splitlines()
    keep = [lines[0]] + [
        ln for ln in lines[1:] if not ln.startswith(tuple(f"{t}," for t in trials))
    ]
    for t in trials:
        keep += [ln for ln in lines[1:] if ln.startswith(f"{t},")][:frames]
    path.write_text("\n".join(keep) + "\n")


def test_a_track_too_short_to_fit_is_left_out_and_named_with_its_line(tmp_path):
    root = write_tracked(tmp_path, heights=(300, 300, 300, 500, 500, 500))
    _cut_tracks(root, ["T2"])
    obs = load_drop(load_dataset(root))
    assert list(obs.table["trial_id"]) == ["T1", "T3", "T4", "T5", "T6"]
    [bad] = obs.left_out
    assert bad["trial"] == "T2" and bad["line"] > 1 and "too short" in bad["reason"]
    assert "1 left out" in obs.source and "T2 (line " in obs.source


def test_recordings_whose_tracks_are_mostly_unreadable_are_refused_naming_the_first(tmp_path):
    root = write_tracked(tmp_path)
    _cut_tracks(root, ["T2", "T3", "T4"])
    with pytest.raises(DatasetError) as err:
        load_drop(load_dataset(root))
    text = str(err.value)
    assert "drop_tracks.csv" in text and "trial 'T2'" in text and "3 of 4 tracks" in text


def test_diagnose_reports_a_bad_recording_in_one_line(tmp_path):
    root = write_tracked(tmp_path)
    path = root / "recordings" / "drop_trials.csv"
    path.write_text(path.read_text().replace("T3,3,6,500", "T3,3,6,fifty"))
    proc = potatodem("diagnose", str(root), "--out", str(tmp_path / "out"))
    assert_one_line_error(proc, "drop_trials.csv", "release_height_mm")


def test_synth_lists_its_cases():
    proc = potatodem("synth", "--list")
    assert proc.returncode == 0, proc.stderr
    for case in ("drop-speed-restitution", "drop-frame-rate", "drop-null", "bulk-high-rolling"):
        assert case in proc.stdout


def test_synth_refuses_an_unknown_case():
    assert_one_line_error(potatodem("synth", "drop-gremlins"), "no synthetic case")


def test_noise_correlation_is_pooled_within_heights_and_shrunk():
    from potatodem.diagnosis.recordings import noise_correlation

    rng = np.random.default_rng(0)
    h = np.repeat([300.0, 500.0], 50)
    a = rng.normal(size=100) + h / 100  # the heights' offsets must not count
    table = pd.DataFrame({"release_height_mm": h, "a": a, "b": 2 * a, "c": rng.normal(size=100)})
    corr = noise_correlation(table, ("a", "b", "c"))
    assert corr[0, 1] == pytest.approx(0.9, abs=1e-9)  # perfectly correlated, shrunk 10 %
    assert abs(corr[0, 2]) < 0.25
    assert np.allclose(np.diag(corr), 1.0)


# --------------------------------------------------------------------------- the specimen


def _rewrite_trials(root, column: str, values) -> None:
    path = root / "recordings" / "drop_trials.csv"
    table = pd.read_csv(path)
    table[column] = values
    path.write_text(table.to_csv(index=False))


def test_a_trial_face_its_piece_does_not_have_names_the_row(tmp_path):
    root = write_tracked(tmp_path)
    _rewrite_trials(root, "face", ["skin", "cut", "cut2", "skin"])
    with pytest.raises(DatasetError) as err:
        load_drop(load_dataset(root))
    message = str(err.value)
    assert "drop_trials.csv: line 4, column 'face'" in message
    assert "no face 'cut2'" in message and "skin, cut, cut1" in message


def test_a_trial_of_another_subtype_is_refused_not_dropped_as_the_test_specimen(tmp_path):
    root = write_tracked(tmp_path)
    _rewrite_trials(root, "subtype", ["single_cut_normal"] * 3 + ["triple_cut_wedge"])
    with pytest.raises(DatasetError) as err:
        load_drop(load_dataset(root))
    assert "line 5, column 'subtype'" in str(err.value)
    assert "tests.drop.specimen" in str(err.value)


def test_trial_sizes_are_all_three_or_none(tmp_path):
    root = write_tracked(tmp_path)
    _rewrite_trials(root, "length_mm", [50.0] * 4)
    _rewrite_trials(root, "width_mm", [40.0] * 4)
    with pytest.raises(DatasetError, match="column 'thickness_mm'.*give all three sizes"):
        load_drop(load_dataset(root))


def test_the_trials_median_mass_and_sizes_and_their_faces_make_the_clump():
    from potatodem.diagnosis.drop_model import trial_specimen

    table = pd.DataFrame(
        {
            "mass_g": [30.0, 32.0, 40.0],
            "face": ["cut", "skin", "cut"],
            "length_mm": [48.0, 50.0, 52.0],
            "width_mm": [38.0, 40.0, 42.0],
            "thickness_mm": [18.0, 20.0, 22.0],
        }
    )
    mass, size, faces = trial_specimen(table)
    assert mass == 32.0 and faces == ["cut", "skin"]
    assert (size.length_m, size.width_m, size.thickness_m) == pytest.approx((0.05, 0.04, 0.02))
    assert trial_specimen(None) == (None, None, [])


def test_face_grids_predict_each_trial_from_its_own_face():
    from potatodem.diagnosis.drop_model import BASE, COMPONENTS, FaceGrids, Grid

    heights = np.array([0.2, 0.4, 0.6])
    theta = np.array(BASE.grid)

    def grid(level):
        values = {c: np.full((len(theta), len(heights)), level) for c in COMPONENTS}
        return Grid(BASE, heights, theta, values, [f"run-{level}"])

    both = FaceGrids({"skin": grid(0.5), "cut": grid(0.2)}, primary="skin")
    at = both.at("ratio", [0.3, 0.3, 0.5], 0.7, np.array(["cut", "skin", "cut"]))
    assert at == pytest.approx([0.2, 0.5, 0.2])
    assert both.at("ratio", [0.3], 0.7) == pytest.approx([0.5])  # no faces: the primary
    assert both.bounds == (theta[0], theta[-1]) and sorted(both.runs) == ["run-0.2", "run-0.5"]


def test_summary_rows_carry_the_degrees_of_freedom_of_their_sd():
    obs = load_drop(load_dataset("dutch15"))
    assert list(obs.table["rebound_dof"]) == list(obs.table["n"].astype(float) - 1.0)


def test_frames_before_the_release_are_measured_and_filmed_on_the_model_too(tmp_path):
    """Tracks that start 0.1 s before the release (the piece still in the hand) give the
    camera a hold of about 0.1 s; the simulated track is then filmed from as long before its
    own release, held at its release height, and its fall is fitted over the same kind of
    frames: the same fitted acceleration as the recording's to 0.1 %. Without a hold,
    nothing before the release."""
    from types import SimpleNamespace

    from potatodem.diagnosis import drop_model
    from potatodem.diagnosis.tracks import track_observables

    fps, hold = 250.0, 0.1
    pre = np.arange(1, int(hold * fps) + 1)[::-1] / -fps  # frames before t = 0
    t, z = drop_track(h0=0.4, e=0.7, fps=fps, noise=0.0)
    t_rec = np.concatenate([pre, t]) - pre[0]
    z_rec = np.concatenate([np.full(pre.size, z[0]), z])
    root = write_tracked(tmp_path, heights=(400,) * 4)
    rows = [pd.DataFrame({"trial_id": f"T{i + 1}", "t_s": t_rec, "z_mm": z_rec * 1000})
            for i in range(4)]  # fmt: skip
    (root / "recordings" / "drop_tracks.csv").write_text(pd.concat(rows).to_csv(index=False))
    camera = load_drop(load_dataset(root)).camera
    assert camera["hold_s"] == pytest.approx(hold, abs=2.5 / fps)
    assert load_drop(load_dataset(write_tracked(tmp_path / "b"))).camera["hold_s"] == 0.0
    run = tmp_path / "run"
    run.mkdir()
    (run / "track.txt").write_text(
        "t_s z_m gap_m\n" + "".join(f"{a:.6f} {b:.6f} {b:.6f}\n" for a, b in zip(t, z, strict=True))
    )
    filmed = drop_model._filmed(
        SimpleNamespace(run_dir=run), {**camera, "noise_m": 2e-4}, "centroid"
    )
    for t_f, z_f, found in filmed:
        assert t_f[-1] == pytest.approx(t[-1] + camera["hold_s"], abs=2 / fps)
        assert np.allclose(z_f[t_f < camera["hold_s"] - 1 / fps], z[0])
        recorded = track_observables(t_rec, z_rec)["acceleration_m_s2"]
        assert track_observables(t_f, z_f, bounces=found)["acceleration_m_s2"] == pytest.approx(
            recorded, rel=1e-3
        )
