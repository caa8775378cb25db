"""Shipped meshes are what geometry.py builds, and LIGGGHTS-readable ASCII STL."""

from potatodem import geometry
from potatodem.experiments import drop
from potatodem.resources import meshes_dir


def test_the_shipped_drop_plate_is_regenerable_from_geometry():
    shipped = (meshes_dir() / drop.PLATE_MESH).read_text()
    built = geometry.stl_text(geometry.plate(drop.PLATE_SIZE_M, drop.PLATE_SIZE_M))
    assert shipped == built
    assert shipped.startswith("solid") and "facet normal 0.0 0.0 1.0" in shipped


def test_a_plate_is_two_upward_triangles_of_the_given_size():
    mesh = geometry.read_stl(geometry.stl_text(geometry.plate(0.4, 0.3, z_m=0.01)))
    assert mesh.cells_dict["triangle"].shape == (2, 3)
    span = mesh.points.max(axis=0) - mesh.points.min(axis=0)
    assert span[0] == 0.4 and abs(span[1] - 0.3) < 1e-12 and span[2] == 0.0
