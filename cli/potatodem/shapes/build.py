"""Build the clump of a subtype at a resolution, with its errors, and cache it on disk.

Building a refined clump takes seconds, so finished clumps are kept under the cache
folder (``$POTATODEM_CACHE`` or ``~/.cache/potatodem``) keyed by a hash of everything
that determines them; a cached clump is byte-for-byte the one that would be rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from potatodem.shapes.clump import CUT_FACE, SKIN, Clump, fill_with_spheres
from potatodem.shapes.library import SUBTYPES, PieceSize, build_solid, cut_count
from potatodem.shapes.refine import label_faces, match_mass_properties, refine_clump
from potatodem.shapes.solid import CutSolid

ALGORITHM = "greedy-cover+refine+match/1"
# Radii are written on a 0.1 um grid: skin spheres on even multiples, cut-face spheres
# on odd ones. LIGGGHTS 3.8.0 ignores per-sphere types in a template, so decks recover
# the cut-face spheres from this parity after insertion (partials/flesh_types.j2).
RADIUS_QUANTUM_M = 1e-7
# The smallest sphere may shrink to this fraction of the inscribed cover's smallest
# sphere during refinement (it sets the time step).
MIN_RADIUS_FRACTION = 0.5


def cache_dir() -> Path:
    return Path(os.environ.get("POTATODEM_CACHE", Path.home() / ".cache" / "potatodem"))


def cached_json(folder: str, key: tuple, compute, dump=lambda v: v, load=lambda d: d):
    """``compute()``, kept in the cache under ``folder/`` by the digest of ``key`` (a tuple
    whose repr fixes the answer): stored as ``dump(value)`` in JSON (floats read back
    exactly), read back through ``load``. A read-only cache computes every time."""
    digest = hashlib.sha256(repr(key).encode()).hexdigest()[:24]
    path = cache_dir() / folder / f"{digest}.json"
    try:
        return load(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError, KeyError):
        pass
    out = compute()
    from potatodem.campaign import write_json_atomic

    try:
        write_json_atomic(path, dump(out))
    except OSError:
        pass
    return out


def encode_radii(radii_m: np.ndarray, faces: tuple[str, ...]) -> np.ndarray:
    """Round radii to the quantum with the parity that marks cut-face spheres."""
    steps = np.round(np.asarray(radii_m) / RADIUS_QUANTUM_M).astype(np.int64)
    for i, face in enumerate(faces):
        odd = steps[i] % 2 == 1
        if (face == CUT_FACE) != odd:
            steps[i] += 1
    return steps * RADIUS_QUANTUM_M


def is_cut_face_radius(radius_m: float) -> bool:
    return int(round(radius_m / RADIUS_QUANTUM_M)) % 2 == 1


def _key(name: str, size: PieceSize, n_spheres: int, grid_points: int) -> str:
    text = json.dumps(
        [
            ALGORITHM,
            name,
            round(size.length_m, 9),
            round(size.width_m, 9),
            round(size.thickness_m, 9),
            n_spheres,
            grid_points,
        ]
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def build_clump(
    name: str, size: PieceSize, n_spheres: int, grid_points: int = 24, use_cache: bool = True
) -> Clump:
    """The refined clump of subtype ``name`` with ``n_spheres`` spheres, cut faces marked.

    ``grid_points``: resolution of the candidate grid of the initial cover.
    """
    path = cache_dir() / "clumps" / f"{_key(name, size, n_spheres, grid_points)}.json"
    if use_cache and path.exists():
        data = json.loads(path.read_text())
        if "semi_axes_m" in data:  # the fitted solid (its sizes' fit samples 0.4 s)
            solid = CutSolid(tuple(data["semi_axes_m"]), SUBTYPES[name][1])
        else:  # an entry from before the solid was kept: keep it now
            solid = build_solid(name, size)
            from potatodem.campaign import write_json_atomic

            try:
                write_json_atomic(path, {**data, "semi_axes_m": list(solid.semi_axes_m)})
            except OSError:
                pass
        return Clump(
            np.array(data["centres_m"]), np.array(data["radii_m"]), tuple(data["faces"]), solid
        )
    solid = build_solid(name, size)
    cover = fill_with_spheres(solid, n_spheres, grid_points=grid_points)
    refined = refine_clump(
        cover,
        min_radius_m=MIN_RADIUS_FRACTION * cover.min_radius_m,
        n_probe=6000,
        max_iterations=100,
    )
    matched = match_mass_properties(refined)
    faces = label_faces(solid, matched.centres_m, matched.radii_m)
    clump = Clump(matched.centres_m, encode_radii(matched.radii_m, faces), faces, solid)
    if use_cache:
        from potatodem.campaign import write_json_atomic

        write_json_atomic(
            path,
            {
                "algorithm": ALGORITHM,
                "subtype": name,
                "centres_m": clump.centres_m,
                "radii_m": clump.radii_m,
                "faces": list(faces),
                "semi_axes_m": list(solid.semi_axes_m),
            },
        )
    return clump


def face_coverage(clump: Clump, n: int = 4000, seed: int = 8) -> dict:
    """Which sphere type forms the outer surface over the cut faces and over the skin.

    For points on each cut face, the sphere whose surface lies outermost along the
    face's normal is the one a contact there touches; the share of cut-face points
    formed by cut-face spheres (and of skin points by skin spheres) says how well the
    two atom types separate flesh from skin at this resolution.
    """
    solid: CutSolid = clump.solid
    rng = np.random.default_rng(seed)
    out = {}
    cut_hits, cut_total = 0, 0
    for cut in solid.cuts:
        normal = cut.unit_normal()
        pts = solid.sample_interior(n, seed=seed)
        pts = pts - np.outer(pts @ normal - cut.offset_m, normal)  # project onto the plane
        pts = pts[solid.contains(pts - 1e-6 * normal)]
        owner = _outermost(clump, pts, normal)
        mask = owner >= 0
        cut_hits += sum(clump.faces[i] == CUT_FACE for i in owner[mask])
        cut_total += int(mask.sum())
    out["cut_face_share_by_cut_spheres"] = cut_hits / cut_total if cut_total else None
    # skin: points on the ellipsoid surface that belong to the piece
    unit = rng.normal(size=(n, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    a = np.asarray(solid.semi_axes_m)
    skin = unit * a
    skin = skin[solid.contains(skin * (1 - 1e-6))]
    normals = skin / a**2
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    owner = _outermost(clump, skin, normals)
    hits = sum(1 for i in owner if i >= 0 and clump.faces[i] == SKIN)
    out["skin_share_by_skin_spheres"] = hits / len(skin) if len(skin) else None
    return out


def _outermost(clump: Clump, points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Index of the sphere reaching furthest along ``normal`` above each point (-1: none).

    ``normal`` is one direction for all points (3,) or one per point (N, 3).
    """
    normals = np.broadcast_to(normal, points.shape)
    rel = points[:, None, :] - clump.centres_m[None, :, :]
    along = np.einsum("nkj,nj->nk", rel, normals)
    across2 = (rel**2).sum(axis=2) - along**2
    inside = across2 < clump.radii_m[None, :] ** 2
    height = np.where(
        inside, -along + np.sqrt(np.clip(clump.radii_m**2 - across2, 0, None)), -np.inf
    )
    best = np.argmax(height, axis=1)
    best[~inside.any(axis=1)] = -1
    return best


@dataclass(frozen=True)
class ClumpReport:
    """A clump's accuracy against its exact cut solid."""

    name: str
    n_spheres: int
    n_cut_face_spheres: int
    min_radius_mm: float
    volume_solid_mm3: float
    volume_error: float
    com_offset_mm: float
    inertia_errors: tuple[float, float, float]
    planar_faces: int
    cut_face_share: float | None
    skin_share: float | None

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def report(name: str, clump: Clump, density_kg_m3: float = 1200.0) -> ClumpReport:
    """The clump's accuracy report, computed once per clump and density (``reports/`` in
    the clump cache: its face-coverage and face-count samples cost 0.3 s)."""
    key = (
        "clump-report/2",
        name,
        clump.centres_m.tolist(),
        clump.radii_m.tolist(),
        clump.faces,
        repr(clump.solid),
        float(density_kg_m3),
    )

    def load(data: dict) -> ClumpReport:
        return ClumpReport(**{**data, "inertia_errors": tuple(data["inertia_errors"])})

    return cached_json(
        "reports", key, lambda: _report(name, clump, density_kg_m3), ClumpReport.to_dict, load
    )


def _report(name: str, clump: Clump, density_kg_m3: float) -> ClumpReport:
    from potatodem.shapes.library import planar_face_count

    props = clump.box_properties(density_kg_m3, n=400_000, seed=99)
    union, solid = props["clump"], props["solid"]
    eig_u = np.linalg.eigvalsh(union["inertia_kg_m2"])
    eig_s = np.linalg.eigvalsh(solid["inertia_kg_m2"])
    coverage = face_coverage(clump)
    return ClumpReport(
        name=name,
        n_spheres=clump.n_spheres,
        n_cut_face_spheres=clump.faces.count(CUT_FACE),
        min_radius_mm=clump.min_radius_m * 1000,
        volume_solid_mm3=solid["volume_m3"] * 1e9,
        volume_error=union["volume_m3"] / solid["volume_m3"] - 1.0,
        com_offset_mm=float(np.linalg.norm(union["com_m"] - solid["com_m"]) * 1000),
        inertia_errors=tuple(float(x) for x in eig_u / eig_s - 1.0),
        planar_faces=planar_face_count(clump.solid),
        cut_face_share=coverage["cut_face_share_by_cut_spheres"],
        skin_share=coverage["skin_share_by_skin_spheres"],
    )


__all__ = ["SUBTYPES", "build_clump", "cut_count", "encode_radii", "face_coverage", "report"]
