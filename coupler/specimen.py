"""The specimen: polydisperse spheres whose centres lie in one x-y plane (paper Section 3).

Pure geometry (size draw, loose placement, porosity) plus the few LIGGGHTS commands that
create the particle system.  Lengths in m, densities in kg/m^3.

Facts of this LIGGGHTS build that shape the set-up (checked by running it):

* Mesh walls in a box that is periodic in z fail (``assertion failed,
  region_neighbor_list_I.h:165``) unless the z extent is several diameters.  Since every
  centre lies in the mid-plane z = L_z/2 and nothing moves in z, a *fixed* z boundary is
  equivalent to a periodic one with L_z > d_max (no particle ever meets its image); the
  slab thickness L_z still sets the wall area L * L_z.
* A mesh whose coordinates span less than 1e-4 (in the unit system) is rejected ("dimensions
  too small"), so platens are strips at least :data:`MIN_MESH_SPAN` long, and the box
  holds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coupler.config import ConfigError, SpecimenConfig

MIN_MESH_SPAN = 1.2e-4
"""Smallest platen length, m (LIGGGHTS rejects meshes spanning less than 1e-4)."""

PARTICLE_TYPE = 1
WALL_TYPE = 2


@dataclass(frozen=True)
class Packing:
    """Particles and the four inner wall faces of a specimen.

    ``positions`` (N, 3) m, ``radii`` (N,) m, ``ids`` (N,) LIGGGHTS atom IDs;
    ``walls`` = (x_left, x_right, y_bottom, y_top) m; ``thickness`` L_z m.
    """

    ids: np.ndarray
    positions: np.ndarray
    radii: np.ndarray
    walls: tuple[float, float, float, float]
    thickness: float

    @property
    def width(self) -> float:
        return self.walls[1] - self.walls[0]

    @property
    def height(self) -> float:
        return self.walls[3] - self.walls[2]

    @property
    def area(self) -> float:
        """Area between the walls, m^2."""
        return self.width * self.height

    @property
    def porosity(self) -> float:
        """2D area porosity of the x-y plane, 1 - sum(pi r^2) / A (Table 1: 0.15)."""
        return area_porosity(self.radii, self.area)


def area_porosity(radii: np.ndarray, area: float) -> float:
    """1 - sum(pi r^2) / area: the paper's 2D porosity of discs of the given radii."""
    return 1.0 - float(np.sum(np.pi * np.asarray(radii) ** 2)) / area


def draw_diameters(spec: SpecimenConfig, rng: np.random.Generator) -> np.ndarray:
    """N diameters (m) in [min_diameter, max_diameter], uniform in d or in d^3."""
    u = rng.random(spec.n_particles)
    lo, hi = spec.min_diameter, spec.max_diameter
    if spec.distribution == "uniform_diameter":
        return lo + (hi - lo) * u
    return (lo**3 + (hi**3 - lo**3) * u) ** (1.0 / 3.0)


def loose_packing(spec: SpecimenConfig, seed: int) -> Packing:
    """Loose, overlap-free placement on a square grid with random jitter.

    Grid spacing s = d_max (1 + placement_gap); each sphere is shifted at random within its
    cell so that it never touches a neighbour or a wall.  Reproducible with ``seed``.
    """
    rng = np.random.default_rng(seed)
    d = draw_diameters(spec, rng)
    n = spec.n_particles
    ncol = math.ceil(math.sqrt(n))
    nrow = math.ceil(n / ncol)
    s = spec.max_diameter * (1.0 + spec.placement_gap)
    cell = np.arange(n)
    free = (s - d)[:, None] / 2.0
    centre = np.stack([(cell % ncol + 0.5) * s, (cell // ncol + 0.5) * s], axis=1)
    xy = centre + rng.uniform(-1.0, 1.0, size=(n, 2)) * free
    z = np.full((n, 1), spec.thickness / 2.0)
    return Packing(
        ids=np.arange(1, n + 1),
        positions=np.hstack([xy, z]),
        radii=d / 2.0,
        walls=(0.0, ncol * s, 0.0, nrow * s),
        thickness=spec.thickness,
    )


def min_gap(packing: Packing) -> float:
    """Smallest surface gap (m) between two spheres or a sphere and a wall (<0: overlap)."""
    xy, r = packing.positions[:, :2], packing.radii
    x0, x1, y0, y1 = packing.walls
    gaps = [
        np.min(xy[:, 0] - r - x0),
        np.min(x1 - xy[:, 0] - r),
        np.min(xy[:, 1] - r - y0),
        np.min(y1 - xy[:, 1] - r),
    ]
    for i in range(len(r) - 1):
        dist = np.hypot(*(xy[i + 1 :] - xy[i]).T) - r[i + 1 :] - r[i]
        gaps.append(dist.min())
    return float(min(gaps))


MAX_WALL_OVERLAP = 0.5
"""Largest sphere-platen overlap, as a fraction of the radius, that :func:`check_walls`
accepts in a specimen file. Consolidated with Table 1's stiffness the loaded platen contacts
overlap by ~1e-2 of the radius at 50 Pa and up to 0.11 at 150 Pa (the demo specimen, 0.31
at 500 Pa): 0.1, the limit before, refused specimens that ``demlbm prepare`` had just made
at 150 Pa. Half a radius is past any loaded contact and short of a sphere outside the
platens (and within the ``coupler.fluid.BEHIND_PLATEN_CELLS`` behind a platen at 6 cells
per diameter)."""


def check_walls(packing: Packing, source: str) -> None:
    """Reject, before LIGGGHTS starts, platens that cross or pass each other, and spheres
    that lie outside the platens or overlap one by more than :data:`MAX_WALL_OVERLAP` of
    their radius.  ``source`` names the input in the message (e.g. the specimen file)."""
    x0, x1, y0, y1 = packing.walls
    if not (x0 < x1 and y0 < y1):
        raise ConfigError(
            f"{source}: platens overlap or are out of order: x_left {x0!r} < x_right {x1!r} "
            f"and y_bottom {y0!r} < y_top {y1!r} must hold")
    xy, r = packing.positions[:, :2], packing.radii
    depth = np.max(np.stack([x0 - (xy[:, 0] - r), xy[:, 0] + r - x1,
                             y0 - (xy[:, 1] - r), xy[:, 1] + r - y1]), axis=0) / r
    worst = int(np.argmax(depth))
    if depth[worst] > MAX_WALL_OVERLAP:
        raise ConfigError(
            f"{source}: particle {int(packing.ids[worst])} overlaps a platen by "
            f"{depth[worst]:.3g} of its radius (at most {MAX_WALL_OVERLAP} accepted): the "
            "platens do not enclose the specimen")


@dataclass(frozen=True)
class Domain:
    """The LIGGGHTS box (m) and the platen length that fits in it."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    platen_length: float


def domain_for(packing: Packing) -> Domain:
    """A box around the specimen that holds platens long enough for LIGGGHTS' mesh check
    and for any motion of a biaxial test (platens twice the initial specimen size)."""
    x0, x1, y0, y1 = packing.walls
    length = max(2.0 * max(packing.width, packing.height), MIN_MESH_SPAN)
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    half = length / 2.0 + 2.0 * float(np.max(packing.radii))
    return Domain(
        lo=(cx - half, cy - half, 0.0),
        hi=(cx + half, cy + half, packing.thickness),
        platen_length=length,
    )


def write_data_file(path: Path, packing: Packing, density: float, domain: Domain) -> Path:
    """LIGGGHTS data file (atom_style granular: id type diameter density x y z)."""
    lines = [
        "demlbm specimen (m, kg/m^3)",
        "",
        f"{len(packing.radii)} atoms",
        "2 atom types",
        "",
        *(f"{lo:.17g} {hi:.17g} {a}lo {a}hi"
          for a, lo, hi in zip("xyz", domain.lo, domain.hi, strict=True)),
        "",
        "Atoms",
        "",
    ]
    for i, p, r in zip(packing.ids, packing.positions, packing.radii, strict=True):
        lines.append(
            f"{i} {PARTICLE_TYPE} {2 * r:.17g} {density:.17g} {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}"
        )
    path.write_text("\n".join(lines) + "\n")
    return path


def system_commands(data_file: Path, max_diameter: float) -> list[str]:
    """Commands that create the particle system from a data file (before materials).

    Neighbour skin 0.3 d_max; positions, velocities and forces stay in the x-y plane
    (``fix setforce NULL NULL 0``; contacts of coplanar spheres have no z component, so
    the torque stays about z).
    """
    return [
        "units si",
        "atom_style granular",
        "atom_modify map array",
        "boundary f f f",
        "newton off",
        "communicate single vel yes",
        f"read_data {data_file}",
        f"neighbor {0.3 * max_diameter!r} bin",
        "neigh_modify delay 0",
    ]


def integrator_commands() -> list[str]:
    """Time integration of the spheres, kept in the x-y plane."""
    return ["fix integrate all nve/sphere", "fix planar all setforce NULL NULL 0.0"]


def read_particles(lmp) -> dict[str, np.ndarray]:
    """Copies of the particle arrays of a :class:`coupler.liggghts.Liggghts` run, rows sorted
    by atom ID (row = ID - 1): ``ids``, ``positions``, ``velocities``, ``angular_velocities``,
    ``forces`` (N, 3) and ``radii``, ``masses`` (N,), SI units.  On several MPI ranks every
    rank gets all particles (:meth:`coupler.liggghts.Liggghts.by_id`, collective)."""
    return {
        "ids": lmp.by_id("id").astype(np.int64),
        "positions": lmp.by_id("x"),
        "velocities": lmp.by_id("v"),
        "angular_velocities": lmp.by_id("omega"),
        "forces": lmp.by_id("f"),
        "radii": lmp.by_id("radius"),
        "masses": lmp.by_id("rmass"),
    }


def restart_commands(restart_file: Path, max_diameter: float) -> list[str]:
    """Commands that re-create the particle system (with contact history) from a LIGGGHTS
    restart file; ``newton`` and neighbour settings are not stored in it."""
    return [
        "atom_modify map array",
        f"read_restart {restart_file}",
        "newton off",
        "communicate single vel yes",
        f"neighbor {0.3 * max_diameter!r} bin",
        "neigh_modify delay 0",
    ]
