"""Stress and strain measures of the specimen (paper Eqs. 9, 10, 27, 28).

Sign convention: compression positive (soil mechanics).  Everything is in the x-y plane
(2 x 2 tensors, indices 0 = x, 1 = y); volumes are the slab volumes ``A * L_z``.

* Particle stress, Eq. (9):  sigma^p_ij = -(1/V_p) sum_c f^c_i r^c_j, with f^c the contact
  force *on* the particle and r^c the vector from its centre to the contact point
  (the minus sign makes compression positive).  V_p = 4/3 pi R^3.
* Average stress, Eq. (10):  sigma_ij = (1/V) sum_p V_p sigma^p_ij, V = A L_z.
* p' = (sigma_1 + sigma_2)/2 and q = (sigma_1 - sigma_2)/2, Eqs. (27)-(28).
* Wall stress: normal platen force / (platen contact length x L_z).
* Inertial number I = gamma_dot d sqrt(rho_s / p') (GDR MiDi 2004), gamma_dot the
  engineering shear strain rate |eps_dot_yy - eps_dot_xx|.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Contacts:
    """Contact forces of one instant, rows are contacts (no fixed order).

    Pair contacts: ``pair_index`` (n, 2) rows into the particle arrays (i, j),
    ``pair_force`` (n, 2) N on particle i from j, ``pair_point`` (n, 2) m.
    Wall contacts: ``wall_index`` (m,) particle rows, ``wall_force`` (m, 2) N on the particle,
    ``wall_point`` (m, 2) m (on the wall plane), ``wall_platen`` (m,) platen number.
    """

    pair_index: np.ndarray
    pair_force: np.ndarray
    pair_point: np.ndarray
    wall_index: np.ndarray
    wall_force: np.ndarray
    wall_point: np.ndarray
    wall_platen: np.ndarray

    @property
    def active_pairs(self) -> np.ndarray:
        """Mask of pair contacts that carry force (hysteretic contacts can touch at zero force)."""
        return np.any(self.pair_force != 0.0, axis=1)


def particle_stresses(positions: np.ndarray, radii: np.ndarray, contacts: Contacts) -> np.ndarray:
    """Eq. (9): (N, 2, 2) particle stress tensors (Pa, compression positive).

    ``positions`` (N, 2) or (N, 3) m, ``radii`` (N,) m.
    """
    xy = positions[:, :2]
    moment = np.zeros((len(radii), 2, 2))
    i, j = contacts.pair_index[:, 0], contacts.pair_index[:, 1]
    f = contacts.pair_force
    np.add.at(moment, i, np.einsum("ca,cb->cab", f, contacts.pair_point - xy[i]))
    np.add.at(moment, j, np.einsum("ca,cb->cab", -f, contacts.pair_point - xy[j]))
    w = contacts.wall_index
    np.add.at(moment, w, np.einsum("ca,cb->cab", contacts.wall_force, contacts.wall_point - xy[w]))
    volume = 4.0 / 3.0 * np.pi * radii**3
    return -moment / volume[:, None, None]


def average_stress(particle_stress: np.ndarray, radii: np.ndarray, volume: float) -> np.ndarray:
    """Eq. (10): (2, 2) average stress (Pa) = (1/V) sum_p V_p sigma^p; ``volume`` V = A L_z."""
    vp = 4.0 / 3.0 * np.pi * radii**3
    return np.einsum("p,pab->ab", vp, particle_stress) / volume


def seepage_stress(positions: np.ndarray, forces: np.ndarray, volume: float) -> np.ndarray:
    """(2, 2) first moment of the hydrodynamic forces on the particles (Pa), compression
    positive like :func:`average_stress`: sigma_h = -(1/V) sum_p (x_p - x_c) (x) F_p,
    x_c the mean particle position.

    The load the fluid puts on the skeleton: a pore pressure higher next to the axial
    platens than next to the lateral ones pushes the particles inwards along y and
    outwards along x (sigma_h,yy > 0 > sigma_h,xx), and the contacts carry it as extra
    deviator (docs/status.md). A uniform pore pressure gives no moment.
    """
    arm = positions[:, :2] - positions[:, :2].mean(axis=0)
    return -np.einsum("pa,pb->ab", arm, forces[:, :2]) / volume


def principal(stress: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal stresses (..., 2) sorted most compressive first, and the angle (rad) of
    sigma_1 from the x axis, of (..., 2, 2) symmetric(ised) tensors."""
    s = 0.5 * (stress + np.swapaxes(stress, -1, -2))
    centre = 0.5 * (s[..., 0, 0] + s[..., 1, 1])
    radius = np.hypot(0.5 * (s[..., 0, 0] - s[..., 1, 1]), s[..., 0, 1])
    angle = 0.5 * np.arctan2(2.0 * s[..., 0, 1], s[..., 0, 0] - s[..., 1, 1])
    return np.stack([centre + radius, centre - radius], axis=-1), angle


def p_q(stress: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (27)-(28): p' = (sigma_1 + sigma_2)/2, q = (sigma_1 - sigma_2)/2 (Pa)."""
    s, _ = principal(stress)
    return 0.5 * (s[..., 0] + s[..., 1]), 0.5 * (s[..., 0] - s[..., 1])


def wall_stress(normal_force: float, contact_length: float, thickness: float) -> float:
    """Platen stress (Pa): compressive normal force (N) / (length (m) x L_z (m))."""
    return normal_force / (contact_length * thickness)


def strains(width: float, height: float, width0: float, height0: float) -> dict[str, float]:
    """Engineering strains, compression positive: axial (y), lateral (x), volumetric (area)."""
    return {
        "axial": (height0 - height) / height0,
        "lateral": (width0 - width) / width0,
        "volumetric": 1.0 - (width * height) / (width0 * height0),
    }


def coordination_number(contacts: Contacts, n_particles: int) -> float:
    """Mean number of force-carrying particle-particle contacts per particle, 2 N_c / N_p."""
    return 2.0 * float(np.count_nonzero(contacts.active_pairs)) / n_particles


def inertial_number(shear_rate: float, diameter: float, density: float, pressure: float) -> float:
    """I = gamma_dot d sqrt(rho_s / p') (dimensionless); quasi-static below ~1e-3."""
    return abs(shear_rate) * diameter * np.sqrt(density / pressure) if pressure > 0 else np.inf


def particle_reynolds(velocities: np.ndarray | None, radii: np.ndarray | None,
                      viscosity: float) -> float:
    """The largest particle Reynolds number ``|v| d / nu`` (``d = 2 R``, kinematic viscosity
    ``nu``, m^2/s) of particles moving at ``velocities`` (N, 3) m/s; 0 without particles or
    before the first step (None). The particle speed is taken in the lab frame, where the
    pore fluid of an undrained specimen is on average at rest: the scale of the slip
    Reynolds number of the paper's "keep the Reynolds number low" (Section 3)."""
    if velocities is None or len(velocities) == 0:
        return 0.0
    speed = np.sqrt((np.asarray(velocities) ** 2).sum(axis=1))
    return float((speed * 2.0 * np.asarray(radii)).max() / viscosity)


def platen_velocity_for(
    inertial: float, diameter: float, density: float, pressure: float, height: float,
    sides_at_rest: bool = False,
) -> float:
    """V_N (m/s) of each of the two axial platens giving inertial number ``inertial`` at p'.

    Constant area (DEM-CV, undrained): eps_dot_yy = 2 V_N / H = -eps_dot_xx, so gamma_dot =
    4 V_N / H. ``sides_at_rest`` (a drained test's start, the side platens held at sigma_c
    and not yet moving): gamma_dot = 2 V_N / H.
    """
    shear_rate = inertial / (diameter * np.sqrt(density / pressure))
    return shear_rate * height / (2.0 if sides_at_rest else 4.0)


def unbalanced_force_ratios(forces: np.ndarray, contacts: Contacts) -> tuple[float, float]:
    """Equilibrium measures: (mean, max) |net in-plane particle force| / mean |contact force|
    of loaded contacts.

    The mean is the usual criterion of DEM codes (PFC's "average ratio"); the max over all
    particles grows with N, since a few lightly held spheres always carry most of the
    residual.  Both (inf, inf) without loaded contacts.
    """
    f = np.linalg.norm(contacts.pair_force[contacts.active_pairs], axis=1)
    if f.size == 0:
        return np.inf, np.inf
    net = np.linalg.norm(forces[:, :2], axis=1) / np.mean(f)
    return float(np.mean(net)), float(np.max(net))


def kinetic_energy(
    masses: np.ndarray, radii: np.ndarray, velocities: np.ndarray, angular_velocities: np.ndarray
) -> float:
    """Translational + rotational kinetic energy (J) of solid spheres (I = 2/5 m R^2)."""
    inertia = 0.4 * masses * radii**2
    return float(
        0.5 * np.sum(masses * np.sum(velocities**2, axis=1))
        + 0.5 * np.sum(inertia * np.sum(angular_velocities**2, axis=1))
    )


def elastic_energy(contacts: Contacts, normal_stiffness: float) -> float:
    """Elastic energy (J) of the contacts on the loading branch, sum |f|^2 / (2 K^n)
    (an upper bound for hysteretic contacts, which unload at E_r K^n)."""
    f2 = np.sum(contacts.pair_force**2) + np.sum(contacts.wall_force**2)
    return float(f2 / (2.0 * normal_stiffness))


def deviatoric_strain_rate_grid(
    positions: np.ndarray,
    velocities: np.ndarray,
    bounds: tuple[float, float, float, float],
    cell: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local deviatoric (maximum shear) strain rate on a grid, from particle velocities.

    Velocities are binned to cells of size ``cell`` (m) within ``bounds`` (x0, x1, y0, y1),
    empty cells filled from their neighbours, then differentiated with central differences:
    gamma_dot = sqrt((du/dx - dv/dy)^2 + (du/dy + dv/dx)^2) (1/s), the engineering shear rate
    that marks shear bands.  Returns the cell-centre x (nx,), y (ny,) and the field (ny, nx).
    """
    x0, x1, y0, y1 = bounds
    nx, ny = max(int((x1 - x0) / cell), 3), max(int((y1 - y0) / cell), 3)
    ix = np.clip(((positions[:, 0] - x0) / (x1 - x0) * nx).astype(int), 0, nx - 1)
    iy = np.clip(((positions[:, 1] - y0) / (y1 - y0) * ny).astype(int), 0, ny - 1)
    count = np.zeros((ny, nx))
    np.add.at(count, (iy, ix), 1.0)
    u, v = np.zeros((ny, nx)), np.zeros((ny, nx))
    np.add.at(u, (iy, ix), velocities[:, 0])
    np.add.at(v, (iy, ix), velocities[:, 1])
    for field in (u, v):
        field[count > 0] /= count[count > 0]
        _fill_empty(field, count > 0)
    hx, hy = (x1 - x0) / nx, (y1 - y0) / ny
    du_dy, du_dx = np.gradient(u, hy, hx)
    dv_dy, dv_dx = np.gradient(v, hy, hx)
    rate = np.hypot(du_dx - dv_dy, du_dy + dv_dx)
    xc = x0 + (np.arange(nx) + 0.5) * hx
    yc = y0 + (np.arange(ny) + 0.5) * hy
    return xc, yc, rate


def _fill_empty(field: np.ndarray, filled: np.ndarray) -> None:
    """Fill empty cells in place with the mean of filled 4-neighbours, repeatedly."""
    filled = filled.copy()
    while not filled.all():
        padded = np.pad(np.where(filled, field, 0.0), 1)
        weight = np.pad(filled.astype(float), 1)
        total = padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
        n = weight[:-2, 1:-1] + weight[2:, 1:-1] + weight[1:-1, :-2] + weight[1:-1, 2:]
        grow = ~filled & (n > 0)
        if not grow.any():
            field[~filled] = 0.0
            return
        field[grow] = total[grow] / n[grow]
        filled |= grow


PAIR_CONTACTS = "pair_contacts"
"""ID of the ``compute pair/gran/local`` (LIGGGHTS allows only one per run)."""


def define_pair_contacts(lmp) -> None:
    """Define the pair-contact compute (``id force contactPoint``) on a Liggghts run."""
    lmp.add_pair_contacts(PAIR_CONTACTS, ("id", "force", "contactPoint"))


def read_contacts(lmp, platens, positions: np.ndarray) -> Contacts:
    """Current contacts of a run as :class:`Contacts`, particle rows = atom ID - 1.

    ``platens`` is the run's :class:`coupler.platens.Platens`; ``positions`` (N, 2|3) m by
    ID give the wall contact points (centre projected onto the platen plane)."""
    if lmp.compute_scalar(f"{PAIR_CONTACTS}_nsum") == 0:  # no rows: the binding cannot
        pair = {
            "id": np.zeros((0, 3)),
            "force": np.zeros((0, 3)),  # extract an empty array
            "contactPoint": np.zeros((0, 3)),
        }
    else:
        pair = lmp.pair_contacts(PAIR_CONTACTS)
    platen, pid, wall_force = platens.wall_contacts()
    rows = pid - 1
    point = positions[rows, :2].copy()
    walls = np.array(platens.walls)
    axis = np.where(platen < 2, 0, 1)
    point[np.arange(len(rows)), axis] = walls[platen]
    return Contacts(
        pair_index=pair["id"][:, :2].astype(int) - 1,
        pair_force=pair["force"][:, :2].copy(),
        pair_point=pair["contactPoint"][:, :2].copy(),
        wall_index=rows,
        wall_force=wall_force.copy(),
        wall_point=point,
        wall_platen=platen,
    )


def measures(
    particles: dict[str, np.ndarray],
    contacts: Contacts,
    wall_tensor: np.ndarray,
    volume: float,
    normal_stiffness: float,
) -> tuple[dict[str, float], np.ndarray]:
    """Scalar measures of one instant and the (N, 2, 2) particle stresses.

    ``particles`` as :func:`coupler.specimen.read_particles`; ``wall_tensor`` (2, 2) Pa from
    the platen forces; ``volume`` = A L_z (m^3).  Keys: sxx, syy, sxy, p, q, ratio (contact
    stress, Eqs. 9-10, 27-28), wall_sxx, wall_syy, wall_p, wall_q, stress_agreement_rel
    (max |contact - wall| normal component / wall p'), coordination, unbalanced_force_ratio
    and max_unbalanced_force_ratio (:func:`unbalanced_force_ratios`),
    kinetic_energy (J), kinetic_ratio (kinetic / elastic energy), overlap_rel (mean overlap of
    loaded contacts / mean diameter).
    """
    radii, pos = particles["radii"], particles["positions"]
    sigma_p = particle_stresses(pos, radii, contacts)
    sigma = average_stress(sigma_p, radii, volume)
    p, q = p_q(sigma)
    wp, wq = p_q(wall_tensor)
    agreement = max(abs(sigma[0, 0] - wall_tensor[0, 0]), abs(sigma[1, 1] - wall_tensor[1, 1]))
    kinetic = kinetic_energy(
        particles["masses"], radii, particles["velocities"], particles["angular_velocities"]
    )
    elastic = elastic_energy(contacts, normal_stiffness)
    loaded = contacts.active_pairs
    i, j = contacts.pair_index[loaded, 0], contacts.pair_index[loaded, 1]
    overlap = radii[i] + radii[j] - np.linalg.norm(pos[i, :2] - pos[j, :2], axis=1)
    mean_unbalanced, max_unbalanced = unbalanced_force_ratios(particles["forces"], contacts)
    row = {
        "sxx": sigma[0, 0],
        "syy": sigma[1, 1],
        "sxy": 0.5 * (sigma[0, 1] + sigma[1, 0]),
        "p": float(p),
        "q": float(q),
        "ratio": float(q / p) if p > 0 else np.nan,
        "wall_sxx": wall_tensor[0, 0],
        "wall_syy": wall_tensor[1, 1],
        "wall_p": float(wp),
        "wall_q": float(wq),
        "stress_agreement_rel": float(agreement / wp) if wp > 0 else np.inf,
        "coordination": coordination_number(contacts, len(radii)),
        "unbalanced_force_ratio": mean_unbalanced,
        "max_unbalanced_force_ratio": max_unbalanced,
        "kinetic_energy": kinetic,
        "kinetic_ratio": kinetic / elastic if elastic > 0 else np.inf,
        "overlap_rel": float(np.mean(overlap) / (2.0 * np.mean(radii))) if overlap.size else 0.0,
    }
    return {k: float(v) for k, v in row.items()}, sigma_p
