"""Cut-tuber solids and their multisphere clumps: a 50 x 40 x 28 mm normal single-cut piece
filled with 10 and 26 spheres, as the smoke and quick presets build it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from potatodem.shapes import CUT_FACE, SKIN, Cut, CutSolid, fill_with_spheres, single_cut_normal

L, W, T = 0.05, 0.04, 0.028
DENSITY = 1200.0


def unit_directions(n: int = 400) -> np.ndarray:
    """``n`` nearly uniform directions (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    polar = np.arccos(1 - 2 * i / n)
    azimuth = np.pi * (1 + 5**0.5) * i
    return np.column_stack(
        [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]
    )


@pytest.fixture(scope="module")
def piece() -> CutSolid:
    return single_cut_normal(L, W, T)


@pytest.fixture(scope="module")
def clump_10(piece):
    return fill_with_spheres(piece, 10)


@pytest.fixture(scope="module")
def clump_26(piece):
    return fill_with_spheres(piece, 26)


@pytest.fixture(scope="module")
def mass_26(clump_26):
    return clump_26.mass_properties(DENSITY)


def volume_error(clump) -> float:
    props = clump.mass_properties(DENSITY)
    return props["clump"]["volume_m3"] / props["solid"]["volume_m3"] - 1.0


# --------------------------------------------------------------------------- the solid


def test_a_normal_single_cut_piece_is_half_an_ellipsoid_with_its_cut_face_up(piece):
    assert piece.semi_axes_m == (L / 2, W / 2, T)
    inside = piece.contains(
        np.array(
            [
                [0, 0, -0.9 * T],
                [0.9 * L / 2, 0, -0.001],
                [0, 0, 0.001],
                [0, 0, -1.01 * T],
                [0, 0.51 * W, -0.001],
            ]
        )
    )
    assert inside.tolist() == [True, True, False, False, False]


def test_an_uncut_ellipsoid_has_the_volume_4_3_pi_abc():
    whole = CutSolid((L / 2, W / 2, T))
    assert whole.volume_m3() == pytest.approx(4 / 3 * math.pi * (L / 2) * (W / 2) * T, rel=1e-12)


def test_half_an_ellipsoid_has_half_its_volume(piece):
    half = 2 / 3 * math.pi * (L / 2) * (W / 2) * T
    assert piece.volume_m3() == pytest.approx(half, rel=0.01)  # Monte Carlo, 400 000 points


def test_a_cut_normal_need_not_be_a_unit_vector():
    scaled = CutSolid((L / 2, W / 2, T), (Cut(normal=(0.0, 0.0, 5.0), offset_m=0.0),))
    unit = single_cut_normal(L, W, T)
    pts = unit.sample_interior(2000, seed=4) * 1.2
    assert (scaled.contains(pts) == unit.contains(pts)).all()


def test_interior_samples_lie_inside_and_fill_the_piece(piece):
    pts = piece.sample_interior(20_000, seed=2)
    assert len(pts) == 20_000 and piece.contains(pts).all()
    # the centroid of a half-ellipsoid lies 3c/8 below its flat face
    assert pts[:, 2].mean() == pytest.approx(-3 * T / 8, rel=0.02)


def test_clearance_is_the_distance_to_the_nearer_of_skin_and_cut_face(piece):
    clearance = piece.clearance_m(np.array([[0.0, 0.0, -0.004], [0.0, 0.0, -0.025]]))
    assert clearance[0] == pytest.approx(0.004, abs=1e-6)  # 4 mm under the cut face
    assert clearance[1] == pytest.approx(T - 0.025, abs=1e-4)  # 3 mm above the skin's bottom


# --------------------------------------------------------------------------- the clump


def test_every_sphere_of_the_clump_lies_inside_the_piece(clump_26, piece):
    directions = unit_directions()
    for centre, radius in zip(clump_26.centres_m, clump_26.radii_m, strict=True):
        # the skin is a sampled surface: allow 0.01 mm
        for shell in (radius - 1e-5, 0.5 * radius):
            assert piece.contains(centre + shell * directions).all(), (centre, radius)


def test_the_piece_gets_the_spheres_it_asked_for_none_smaller_than_35_percent(clump_10, clump_26):
    assert clump_10.n_spheres == 10 and clump_26.n_spheres == 26
    for clump in (clump_10, clump_26):
        assert clump.min_radius_m >= 0.35 * clump.radii_m.max()
        assert len(clump.faces) == clump.n_spheres


def test_spheres_touching_the_cut_plane_are_labelled_cut(clump_26, piece):
    gap = piece.cut_face_distance_m(clump_26.centres_m) - clump_26.radii_m
    faces = np.array(clump_26.faces)
    touching = gap <= 1e-6
    assert touching.sum() >= 5  # the flat face is tiled by spheres tangent to it
    assert (faces[touching] == CUT_FACE).all()
    assert set(faces) == {CUT_FACE, SKIN}
    # a skin sphere is further from the cut plane than any cut-face sphere
    assert gap[faces == SKIN].min() > gap[faces == CUT_FACE].max()


def test_a_clump_of_an_uncut_ellipsoid_is_all_skin():
    clump = fill_with_spheres(CutSolid((L / 2, W / 2, T)), 5, grid_points=12, n_samples=3000)
    assert clump.faces == (SKIN,) * 5


def test_26_spheres_miss_less_than_30_percent_of_the_volume(clump_26):
    error = volume_error(clump_26)
    assert -0.30 < error < 0.0  # spheres never poke out, so the clump is smaller


def test_more_spheres_miss_less_volume(clump_10, clump_26):
    assert volume_error(clump_10) < volume_error(clump_26) < 0.0


def test_the_clump_sits_where_the_piece_is(mass_26, clump_26):
    solid, union = mass_26["solid"], mass_26["clump"]
    assert solid["com_m"][2] == pytest.approx(-3 * T / 8, rel=0.02)
    assert union["com_m"][2] == pytest.approx(solid["com_m"][2], abs=0.002)
    assert union["mass_kg"] < solid["mass_kg"]
    assert solid["mass_kg"] == pytest.approx(
        DENSITY * 2 / 3 * math.pi * (L / 2) * (W / 2) * T, rel=0.01
    )
    # the long axis (x) is the axis of least inertia of the piece and of the clump
    for inertia in (solid["inertia_kg_m2"], union["inertia_kg_m2"]):
        diagonal = np.diag(inertia)
        assert np.argmin(diagonal) == 0
        np.testing.assert_allclose(inertia, inertia.T)


def test_the_clump_reaches_down_to_the_skins_lowest_point(clump_26):
    assert clump_26.extent_m() == pytest.approx(T, abs=0.001)
    assert clump_26.extent_m() <= T + 1e-5


def test_template_lines_carry_x_y_z_r_and_optionally_the_flesh_type(clump_10):
    lines = clump_10.to_template_lines()
    assert len(lines) == 10
    values = np.array([[float(v) for v in line.split()] for line in lines])
    np.testing.assert_allclose(values[:, :3], clump_10.centres_m, rtol=1e-8)
    np.testing.assert_allclose(values[:, 3], clump_10.radii_m, rtol=1e-8)
    typed = clump_10.to_template_lines(flesh_type=3)
    types = [int(line.split()[4]) for line in typed]
    assert types == [3 if face == CUT_FACE else 1 for face in clump_10.faces]


def test_a_clump_needs_at_least_one_sphere(piece):
    with pytest.raises(ValueError, match="at least one sphere"):
        fill_with_spheres(piece, 0)


# --------------------------------------------------------------------------- mass properties


def _spheres(centres, radii):
    return fill_with_spheres(single_cut_normal(L, W, T), 1).__class__(
        np.array(centres, dtype=float),
        np.array(radii, dtype=float),
        tuple(SKIN for _ in radii),
        single_cut_normal(L, W, T),
    )


def test_a_lone_sphere_has_its_exact_volume_centre_and_inertia():
    props = _spheres([[0.01, -0.02, 0.003]], [0.014])._union_properties(DENSITY, 1000, 0)
    volume = 4 / 3 * math.pi * 0.014**3
    assert props["volume_m3"] == pytest.approx(volume, rel=1e-12)
    np.testing.assert_allclose(props["com_m"], [0.01, -0.02, 0.003], rtol=1e-12)
    np.testing.assert_allclose(
        props["inertia_kg_m2"], 0.4 * DENSITY * volume * 0.014**2 * np.eye(3), rtol=1e-12
    )


def test_two_apart_spheres_have_their_summed_volume_and_centre_exactly():
    clump = _spheres([[-0.02, 0, 0], [0.02, 0, 0]], [0.01, 0.005])
    props = clump._union_properties(DENSITY, 200_000, 0)
    v1, v2 = 4 / 3 * math.pi * 0.01**3, 4 / 3 * math.pi * 0.005**3
    assert props["volume_m3"] == pytest.approx(v1 + v2, rel=1e-12)
    com = (-0.02 * v1 + 0.02 * v2) / (v1 + v2)
    np.testing.assert_allclose(props["com_m"], [com, 0, 0], atol=1e-12)
    # about the x axis: the spheres' own moments; about y: plus the parallel-axis terms
    ixx = 0.4 * DENSITY * (v1 * 0.01**2 + v2 * 0.005**2)
    iyy = ixx + DENSITY * (v1 * (-0.02 - com) ** 2 + v2 * (0.02 - com) ** 2)
    np.testing.assert_allclose(np.diag(props["inertia_kg_m2"]), [ixx, iyy, iyy], rtol=5e-3)


def test_two_overlapping_spheres_count_their_lens_once():
    r, d = 0.01, 0.012
    props = _spheres([[0, 0, 0], [d, 0, 0]], [r, r])._union_properties(DENSITY, 200_000, 0)
    lens = math.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    assert props["volume_m3"] == pytest.approx(2 * 4 / 3 * math.pi * r**3 - lens, rel=3e-3)
    np.testing.assert_allclose(props["com_m"], [d / 2, 0, 0], atol=2e-5)


def test_a_liggghts_template_is_centred_on_the_centre_of_mass_with_its_mass_and_inertia(
    clump_26,
):
    template = clump_26.liggghts_template(DENSITY)
    props = clump_26.mass_properties(1.0)["clump"]
    rows = np.array([[float(v) for v in line.split()] for line in template.lines])
    np.testing.assert_allclose(rows[:, :3], clump_26.centres_m - props["com_m"], atol=1e-11)
    np.testing.assert_allclose(rows[:, 3], clump_26.radii_m, rtol=1e-8)
    assert template.mass_kg == pytest.approx(DENSITY * props["volume_m3"], rel=1e-12)
    i = DENSITY * props["inertia_kg_m2"]
    assert template.inertia_kg_m2 == pytest.approx(
        (i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2]), rel=1e-12
    )
