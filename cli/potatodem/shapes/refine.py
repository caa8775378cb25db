"""Refine a clump so that its sphere union matches the cut solid.

An inscribed set cover (``fill_with_spheres``) never pokes out of the tuber and so misses
10–25 % of its volume. Here the centres and radii are then adjusted together to make
the union's occupancy agree with the solid's on a cloud of probe points (uniform in the
bounding box and concentrated near the surface), with penalties that pull the union's
volume and principal inertia onto the solid's. The union is smoothed for the optimiser:
its signed distance is a soft maximum over the spheres and its occupancy a logistic of
that distance, so the objective has a closed-form gradient (L-BFGS-B, radii bounded
below by the time-step limit). The reported errors are then measured on the hard union
by an independent Monte Carlo (``Clump.mass_properties``), not on the smoothed one.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

from potatodem.shapes.clump import CUT_FACE, SKIN, Clump
from potatodem.shapes.solid import CutSolid


def _probe_points(solid: CutSolid, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Uniform box points (for volume and inertia) and near-surface points (for shape)."""
    rng = np.random.default_rng(seed)
    lo, hi = solid.bounding_box(seed=seed)
    pad = 0.08 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    uniform = rng.uniform(lo, hi, size=(n, 3))
    inside = solid.sample_interior(n // 2, seed=seed + 7)
    jitter = rng.normal(scale=0.04 * float((hi - lo).min()), size=inside.shape)
    near = inside + jitter
    return uniform, near, float(np.prod(hi - lo))


def _occupancy(points, centres, radii, tau):
    """Soft occupancy of the union and the pieces of its gradient."""
    diff = points[:, None, :] - centres[None, :, :]
    dist = np.sqrt((diff**2).sum(axis=2)) + 1e-12
    signed = (radii[None, :] - dist) / tau
    top = signed.max(axis=1, keepdims=True)
    weights = np.exp(signed - top)
    total = weights.sum(axis=1, keepdims=True)
    soft = tau * (np.log(total[:, 0]) + top[:, 0])  # smooth max of r_i - d_i
    weights /= total
    occ = 1.0 / (1.0 + np.exp(-soft / tau))
    return occ, weights, diff / dist[:, :, None]


def _inertia(points, occ, box_volume):
    """Volume, first moments and second moments of the occupied part of a uniform cloud."""
    cell = box_volume / len(points)
    volume = cell * occ.sum()
    first = cell * (occ[:, None] * points).sum(axis=0)
    second = cell * np.einsum("n,ni,nj->ij", occ, points, points)
    return volume, first, second


def _principal_inertia(volume, first, second):
    com = first / volume
    central = second - volume * np.outer(com, com)
    return np.trace(central) * np.eye(3) - central


def refine_clump(
    clump: Clump,
    min_radius_m: float,
    n_probe: int = 12_000,
    weight_volume: float = 30.0,
    weight_inertia: float = 10.0,
    max_iterations: int = 250,
    seed: int = 11,
) -> Clump:
    """Adjust ``clump``'s centres and radii so its union matches ``clump.solid``.

    ``min_radius_m`` bounds every radius from below (it sets the time step).
    """
    solid = clump.solid
    uniform, near, box_volume = _probe_points(solid, n_probe, seed)
    points = np.concatenate([uniform, near])
    target = solid.contains(points).astype(float)
    target_u = target[: len(uniform)]
    vol_s, first_s, second_s = _inertia(uniform, target_u, box_volume)
    inertia_s = np.diag(_principal_inertia(vol_s, first_s, second_s))
    scale = float(np.max(solid.semi_axes_m))
    tau = 0.02 * float(np.min(solid.semi_axes_m))
    n = clump.n_spheres

    def unpack(x):
        return x[: 3 * n].reshape(n, 3) * scale, x[3 * n :] * scale

    def loss(x):
        centres, radii = unpack(x)
        occ, weights, unit = _occupancy(points, centres, radii, tau)
        dmiss = 2.0 * (occ - target) / len(points)
        shape_loss = float(((occ - target) ** 2).mean())
        d_soft = dmiss * occ * (1 - occ) / tau  # d loss / d soft distance, per point

        occ_u = occ[: len(uniform)]
        vol, first, second = _inertia(uniform, occ_u, box_volume)
        inertia = np.diag(_principal_inertia(vol, first, second))
        vol_err = vol / vol_s - 1.0
        inertia_err = inertia / inertia_s - 1.0
        total = shape_loss + weight_volume * vol_err**2 + weight_inertia * (inertia_err**2).sum()

        # gradient of the volume and inertia penalties with respect to each uniform point's
        # occupancy: finite-difference-free, since both are linear in the occupancies
        cell = box_volume / len(uniform)
        com = first / vol
        r = uniform - com
        r2 = (r**2).sum(axis=1)
        d_inertia_d_occ = cell * (r2[:, None] - r**2)  # diagonal of the point's contribution
        d_pen = weight_volume * 2 * vol_err * cell / vol_s + weight_inertia * 2 * (
            inertia_err / inertia_s * d_inertia_d_occ
        ).sum(axis=1)
        d_occ_u = d_pen * occ_u * (1 - occ_u) / tau
        d_soft[: len(uniform)] += d_occ_u

        grad_r = (d_soft[:, None] * weights).sum(axis=0)
        grad_c = (d_soft[:, None, None] * weights[:, :, None] * unit).sum(axis=0)
        grad = np.concatenate([grad_c.ravel(), grad_r]) * scale
        return total, grad

    x0 = np.concatenate([clump.centres_m.ravel(), clump.radii_m]) / scale
    bounds = [(None, None)] * (3 * n) + [(min_radius_m / scale, None)] * n
    best = optimize.minimize(
        loss, x0, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": max_iterations}
    )
    centres, radii = unpack(best.x)
    return Clump(
        centres_m=centres, radii_m=radii, faces=label_faces(solid, centres, radii), solid=solid
    )


def label_faces(
    solid: CutSolid, centres: np.ndarray, radii: np.ndarray, n_surface: int = 400
) -> tuple[str, ...]:
    """``"cut"`` for spheres that make up the cut faces, ``"skin"`` for the others.

    Each sphere's exposed surface (the part not inside another sphere) is sampled; an
    exposed point belongs to a cut face when a cut plane is nearer to it than the skin
    (the ellipsoid surface). At coarse resolution one sphere forms both, so each sphere
    goes to the surface it covers the larger share of (its exposed cut area over all
    exposed cut area, against the same for skin): this maximises the summed shares of
    cut face formed by cut spheres and of skin formed by skin spheres.
    """
    if not solid.cuts:
        return tuple(SKIN for _ in radii)
    i = np.arange(n_surface) + 0.5
    polar = np.arccos(1 - 2 * i / n_surface)
    azimuth = np.pi * (1 + 5**0.5) * i
    unit = np.column_stack(
        [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]
    )
    tree = solid.skin_tree(20_000)
    cut_area = np.zeros(len(radii))
    skin_area = np.zeros(len(radii))
    for k, (c, r) in enumerate(zip(centres, radii, strict=True)):
        pts = c + r * unit
        others = np.delete(np.arange(len(radii)), k)
        d2 = ((pts[:, None, :] - centres[None, others, :]) ** 2).sum(axis=2)
        exposed = pts[~(d2 < radii[others] ** 2).any(axis=1)]
        if len(exposed) == 0:
            continue
        to_skin, _ = tree.query(exposed)
        to_cut = np.min(
            [np.abs(cut.offset_m - exposed @ cut.unit_normal()) for cut in solid.cuts], axis=0
        )
        patch = 4 * np.pi * r**2 / n_surface
        cut_area[k] = patch * (to_cut < to_skin).sum()
        skin_area[k] = patch * (to_cut >= to_skin).sum()
    cut_share = cut_area / max(cut_area.sum(), 1e-30)
    skin_share = skin_area / max(skin_area.sum(), 1e-30)
    return tuple(
        CUT_FACE if cs > ss else SKIN for cs, ss in zip(cut_share, skin_share, strict=True)
    )


def match_mass_properties(
    clump: Clump,
    density_kg_m3: float = 1000.0,
    n: int = 300_000,
    iterations: int = 4,
    seed: int = 5,
) -> Clump:
    """Scale radii (k) and the centres' spread about the centre of mass (s) so that the
    hard union's volume and mean principal inertia equal the solid's.

    Each step measures both on one fixed Monte Carlo cloud and corrects k from the
    volume ratio (V ~ k^3) and s from the inertia ratio (I ~ V L^2).
    """
    rng = np.random.default_rng(seed)
    a = np.asarray(clump.solid.semi_axes_m)
    lo, hi = -1.3 * a, 1.3 * a
    pts = rng.uniform(lo, hi, size=(n, 3))
    box = float(np.prod(hi - lo))

    def props(centres, radii):
        probe = Clump(centres, radii, clump.faces, clump.solid)
        mask = probe.union_contains(pts)
        inside = pts[mask]
        volume = box * mask.mean()
        com = inside.mean(axis=0)
        r = inside - com
        central = (r.T @ r) / len(r) * volume
        inertia = np.trace(central) - np.diag(central)
        return volume, com, inertia

    solid_mask = clump.solid.contains(pts)
    inside = pts[solid_mask]
    vol_s = box * solid_mask.mean()
    r = inside - inside.mean(axis=0)
    central = (r.T @ r) / len(r) * vol_s
    inertia_s = np.trace(central) - np.diag(central)

    centres, radii = clump.centres_m.copy(), clump.radii_m.copy()
    for _ in range(iterations):
        volume, com, inertia = props(centres, radii)
        k = (vol_s / volume) ** (1.0 / 3.0)
        radii = radii * k
        volume, com, inertia = props(centres, radii)
        s = np.sqrt((inertia_s.mean() / vol_s) / (inertia.mean() / volume))
        centres = com + (centres - com) * s
    return Clump(
        centres_m=centres,
        radii_m=radii,
        faces=label_faces(clump.solid, centres, radii),
        solid=clump.solid,
    )
