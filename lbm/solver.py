"""FluidSolver: assembles the kernels into a D3Q15 PSM fluid with moving platens.

All inputs and outputs are SI unless the name ends in ``_lu``; conversions go through
the one :class:`lbm.units.UnitConverter`. Geometry: the lattice box has ``shape = (nx,
ny, nz)`` cells, its lower corner at ``origin`` (m); cell ``(i, j, k)`` has its centre at
``origin + (idx + 0.5) dx``. Field arrays are indexed ``[z, y, x]``.

One :meth:`FluidSolver.step`: bulk fused collide-stream (PSM where particles are, BGK
elsewhere; Eqs. 11-24) -> platen bounce-back pass (:mod:`lbm.walls`) -> optional body
force -> swap -> platens advance by ``velocity * dt`` (covering / uncovering cells) ->
instability check (:func:`lbm.diagnostics.check_stats`, on the unstable cells the bulk kernel
and the platen pass count among the fluid cells, the fluid rectangle: never the cells inside
the platens). Forces on particles and platens are those of the last step.

Two storage schemes compute the same steps (to rounding): two grids with the pull kernels
of :mod:`lbm.kernels.bgk` / :mod:`lbm.kernels.psm`, and one grid advanced in place by the AA
pattern (:mod:`lbm.inplace`; half the memory, 1.4-1.6x faster on memory-bound grids).
"""

import contextlib
import time

import numba
import numpy as np

from lbm.diagnostics import check_stats, speed_limit_u2
from lbm.fields import add_body_force, body_force_increments, moments, set_equilibrium
from lbm.inplace import InPlacePopulations
from lbm.kernels.bgk import bgk_step
from lbm.kernels.psm import psm_step
from lbm.kernels.stores import full_on_line
from lbm.lattice import CS2, Q
from lbm.platen_motion import PlatenMotion, PlatenState  # noqa: F401  (PlatenState: public here)
from lbm.solids import (
    MappingReuse,
    check_periodic_reach,
    check_radii,
    map_spheres,
    numbered_as_given,
    row_order,
)
from lbm.walls import wall_step

MAGIC = 3.0 / 16.0
#: z planes are split into this many chunks for the force sums (see psm_step)
FORCE_CHUNKS = 8
#: lattices smaller than this run serially (see FluidSolver.step)
SERIAL_CELLS = 32768
_PRECISIONS = {"fp64": np.float64, "fp32": np.float32}
_WALLS = {True: "xy", False: "", "xy": "xy", "y": "y", "": ""}


@contextlib.contextmanager
def threads_for(cells):
    """Run the enclosed kernels on one numba thread when the lattice has fewer than
    ``SERIAL_CELLS`` cells (there a parallel launch costs more than the work)."""
    if cells >= SERIAL_CELLS:
        yield
        return
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(threads)


def restore_particles(lattice, d) -> None:
    """The particles of a state dict ``d`` on ``lattice`` (either solver): mapped where the
    saved run last mapped them (``mapped_centres``, absent from older states: the
    centres), then set at their saved centres, so the run goes on bit-identically whatever
    its :class:`lbm.solids.MappingReuse` distance. The count of mappings goes on from the
    saved one (``mappings``; older states: from the count before)."""
    lattice.mapping.forget()
    mappings = int(d.get("mappings", lattice.mapping.mappings))
    rest = (d["vels"], d["omegas"], d["radii"])
    mapped = d.get("mapped_centres", d["centres"])
    if not np.array_equal(mapped, d["centres"]):
        lattice._set_particle_arrays(mapped, *rest)
    lattice._set_particle_arrays(d["centres"], *rest)
    lattice.mapping.mappings = mappings


def particles_to_lu(units, origin, positions, velocities, omegas, radii, shape, walls):
    """Check SI particle arrays ((N,3), (N,3), (N,3), (N,)) and convert them to the kernels'
    lattice coordinates: (centres, velocities, angular velocities, radii), cell i at i.

    ``shape`` (nx, ny, nz) and ``walls`` (the axes with platens, "xy", "y" or "") say which
    of x and y are periodic, where no sphere may reach its own image
    (:func:`lbm.solids.check_periodic_reach`). z, periodic too, is not checked: the paper's
    slab is 13 cells thick for spheres up to 11.5 cells across, whose reach (radius plus half
    a cell diagonal, 6.64) passes half the period (6.5), yet at most a corner sliver of a
    cell lies within reach of both a sphere and its z image, and each plane maps the nearest
    image only (a review measured the mapped volume within 1.6e-4 of 4/3 pi R^3 there).
    """
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    n = len(pos)
    vel = np.asarray(velocities, dtype=np.float64).reshape(n, 3)
    om = np.asarray(omegas, dtype=np.float64).reshape(n, 3)
    rad = np.asarray(radii, dtype=np.float64).reshape(n)
    if not (np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(om).all()):
        raise ValueError("particle positions, velocities and omegas must be finite")
    rad_lu = units.length_to_lu(rad)
    check_radii(rad_lu)
    check_periodic_reach(rad_lu, {a: length for a, length in zip("xy", shape[:2], strict=True)
                                  if a not in walls})
    return (units.length_to_lu(pos - origin) - 0.5, units.velocity_to_lu(vel),
            units.angular_velocity_to_lu(om), rad_lu)


def body_force_to_lu(units, force_density_si):
    """A uniform body force per unit volume (N/m^3, 3 finite numbers) in lattice units."""
    force = np.asarray(force_density_si, dtype=np.float64)
    if force.shape != (3,) or not np.isfinite(force).all():
        raise ValueError(f"the body force must be 3 finite numbers (N/m^3), got {force!r}")
    return units.force_to_lu(force * units.dx**3)


def equilibrium_density(density_lu, shape):
    """``density_lu`` broadcast to ``shape`` (nz, ny, nx), float64; ValueError unless every
    value is finite and positive."""
    rho = np.broadcast_to(np.asarray(density_lu, dtype=np.float64), shape)
    if not (np.isfinite(rho).all() and (rho > 0.0).all()):
        raise ValueError("the lattice density must be finite and positive everywhere "
                         "(lattice units, reference 1)")
    return rho


def collide_stream(lattice, solids: bool, bulk, rect) -> None:
    """One step of :class:`FluidSolver` or :class:`lbm.parallel.ParallelFluid` on its local
    arrays: the fused collide-and-stream (PSM with ``solids``, Eqs. 20-24, else BGK, Eq. 13),
    the moving platens (rectangle ``rect`` in local cells), the body force, the swap of ``f``
    and ``g``. Particle forces are summed into ``lattice._acc``, and the unstable cells of
    the instability check counted into ``lattice._stats``, over the ``bulk`` cells (``x0, x1,
    y0, y1``: the owned interior of the fluid rectangle, all owned cells without platens)
    and the perimeter cells of ``lattice._window``."""
    tau = lattice.units.tau
    u2_limit = speed_limit_u2(lattice.mach_limit)
    if solids:
        psm_step(lattice._f, lattice._g, tau, lattice._omega_m, lattice._eps, lattice._ids,
                 lattice._centres, lattice._vels, lattice._omegas, lattice._period, bulk,
                 lattice._acc, u2_limit, lattice._stats)
    else:
        bgk_step(lattice._f, lattice._g, 1.0 / tau, lattice._omega_m, bulk, u2_limit,
                 lattice._stats)
    if lattice.walls:
        wall_step(lattice._f, lattice._g, rect, "x" in lattice.walls, lattice._wall_velocity(),
                  tau, lattice._omega_m, lattice._eps, lattice._ids, lattice._centres,
                  lattice._vels, lattice._omegas, lattice._period, lattice._acc, lattice._wacc,
                  lattice._window, u2_limit, lattice._stats)
    if lattice._body_force.any():
        add_body_force(lattice._g, body_force_increments(lattice._body_force))
    lattice._f, lattice._g = lattice._g, lattice._f


def collide_stream_in_place(lattice, bulk, rect) -> None:
    """The in-place twin of :func:`collide_stream` (``lattice._inplace``, :mod:`lbm.inplace`):
    the bulk kernel on the ``bulk`` cells (the interior of the fluid rectangle, where it also
    sums the particle forces and counts the unstable cells), the platens' perimeter pass on
    the cells of ``lattice._window``, the body force."""
    platens = (rect, "x" in lattice.walls, lattice._wall_velocity(),
               lattice._wacc) if lattice.walls else None
    lattice._inplace.step(lattice.units.tau, lattice._omega_m, lattice._eps, lattice._ids,
                          lattice._centres, lattice._vels, lattice._omegas, lattice._period,
                          lattice._acc, speed_limit_u2(lattice.mach_limit), lattice._stats,
                          platens, bulk, lattice._window)
    if lattice._body_force.any():
        lattice._inplace.add_to_directions(body_force_increments(lattice._body_force))


class FluidSolver(PlatenMotion):
    """D3Q15 lattice-Boltzmann fluid with partially saturated spheres and platens.

    Parameters
    ----------
    shape : (nx, ny, nz) ints
        Lattice size in cells.
    units : UnitConverter
    origin : (3,) float
        SI position (m) of the lower corner of the lattice box.
    precision : "fp64" or "fp32"
        Storage of the shifted populations ``f_i - w_i``; the bulk collision computes in the
        same type (the platen pass and the force sums in fp64).
    walls : True, False, "xy" or "y"
        True/"xy": four platens (x and y), periodic in z. "y": y platens only, periodic
        in x and z (channel flows). False: fully periodic.
    mach_limit : float
        Largest allowed ``|u|/c_s`` before :class:`lbm.diagnostics.LatticeInstability`.
    collision : "bgk" or "trt"
        "bgk": the paper's single relaxation time (Eq. 13). "trt": two relaxation times
        with the "magic" product ``(tau - 1/2)(tau_odd - 1/2) = 3/16``, which makes the
        bounce-back/PSM wall location independent of tau (same viscosity, Eq. 14).
    scheme : "aa" or "pull"
        Population storage: "aa" one grid advanced in place (the AA pattern,
        :mod:`lbm.inplace`), "pull" two grids (the scheme of :class:`lbm.parallel.ParallelFluid`:
        a serial "pull" run and an MPI run agree bit for bit). Same steps to round-off.
    remap_distance_lu : float
        Cells a particle centre may move from where it was last mapped before the spheres
        are mapped again (:class:`lbm.solids.MappingReuse`); 0 maps at every
        :meth:`set_particles`.
    """

    def __init__(self, shape, units, origin=(0.0, 0.0, 0.0), precision="fp64", walls=True,
                 mach_limit=0.3, collision="bgk", scheme="aa", remap_distance_lu=0.0):
        if precision not in _PRECISIONS:
            raise ValueError(f"precision must be 'fp64' or 'fp32', got {precision!r}")
        if collision not in ("bgk", "trt"):
            raise ValueError(f"collision must be 'bgk' or 'trt', got {collision!r}")
        if walls not in _WALLS:
            raise ValueError(f"walls must be True, False, 'xy' or 'y', got {walls!r}")
        if scheme not in ("aa", "pull"):
            raise ValueError(f"scheme must be 'aa' or 'pull', got {scheme!r}")
        nx, ny, nz = (int(n) for n in shape)
        if min(nx, ny, nz) < 3:
            raise ValueError(f"shape {shape} must have at least 3 cells per axis")
        self.shape = (nx, ny, nz)
        self.units = units
        self.origin = np.asarray(origin, dtype=np.float64)
        self.precision = precision
        self.walls = _WALLS[walls]
        speed_limit_u2(mach_limit)  # ValueError unless 0 < mach_limit <= 1
        self.mach_limit = float(mach_limit)
        self.collision = collision
        tau = units.tau
        self._omega_m = 1.0 / tau if collision == "bgk" else 1.0 / (0.5 + MAGIC / (tau - 0.5))
        dtype = _PRECISIONS[precision]
        self.scheme = scheme
        if self.scheme == "aa":
            self._inplace = InPlacePopulations((nz, ny, nx), dtype)
        else:
            self._f = full_on_line((Q, nz, ny, nx), dtype, 0)
            self._g = full_on_line((Q, nz, ny, nx), dtype, 0)
        self._eps = full_on_line((2, nz, ny, nx), np.float32, 0)
        self._ids = full_on_line((2, nz, ny, nx), np.int32, -1)
        self.mapping = MappingReuse(remap_distance_lu)
        self._stats = np.zeros(nz)
        self._wacc = np.zeros((nz, 4, 6))
        self._period = np.array([0.0 if "x" in self.walls else nx,
                                 0.0 if "y" in self.walls else ny, nz], dtype=np.float64)
        self._body_force = np.zeros(3)
        self._set_particle_arrays(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                                  np.zeros(0))
        self.step_count = 0
        self.time_split = {"kernel": 0.0, "mapping": 0.0, "forces": 0.0}
        self._window = np.array([0, nx, 0, ny], dtype=np.int64)
        self._init_platens()

    # ---- set-up ---------------------------------------------------------------------------
    # ---- hooks of lbm.platen_motion.PlatenMotion -------------------------------------------
    _keeps_books = True

    def _mean_density_lu(self):
        return moments(self._populations(), np.zeros(3))[0].mean()

    def _populations(self):
        """(Q, nz, ny, nx) shifted post-collision populations: the solver's own array in
        the pull scheme (do not modify it), a copy in the in-place one."""
        return self._inplace.array() if self.scheme == "aa" else self._f

    _cell_shift = np.zeros(2, dtype=np.int64)

    def _exchange_ghosts(self, f):
        """One process: no ghost layers."""

    def _sum_over_ranks(self, a):
        return a

    def set_particles(self, positions, velocities, omegas, radii):
        """Set the particles (SI arrays (N,3), (N,3), (N,3), (N,)) and re-map the solids."""
        t0 = time.perf_counter()
        self._set_particle_arrays(*particles_to_lu(self.units, self.origin, positions,
                                                   velocities, omegas, radii, self.shape,
                                                   self.walls))
        self.time_split["mapping"] += time.perf_counter() - t0

    def _set_particle_arrays(self, centres, vels, omegas, radii):
        """Keep the particles (lattice units) as given, for :meth:`state`, and hand the
        kernels a copy in :func:`lbm.solids.row_order` (``_src``: the given index of each
        kernel particle; forces are put back in the given order). Where the last mapping is
        kept (``mapping``), the kernels keep its order too."""
        self._particles_lu = tuple(np.array(a, dtype=np.float64)
                                   for a in (centres, vels, omegas, radii))
        keep = self.mapping.keeps(self._particles_lu[0], self._particles_lu[3])
        if not keep:
            self._src = row_order(centres)
        self._centres, self._vels, self._omegas, self._radii = (
            np.ascontiguousarray(a[self._src]) for a in self._particles_lu)
        self._acc = np.zeros((self._force_chunks(), len(centres), 6))
        self._particle_force = np.zeros((len(centres), 6))
        if not keep:
            map_spheres(self._centres, self._radii, self._period > 0, self._eps, self._ids)
            self.mapping.mapped(self._particles_lu[0], self._particles_lu[3])

    def _force_chunks(self):
        """Fixed number of z chunks for the force sums: reproducible for any thread count."""
        return min(self.shape[2], FORCE_CHUNKS)

    def set_body_force(self, force_density_si):
        """Uniform body force per unit volume, N/m^3, shape (3,)."""
        self._body_force = body_force_to_lu(self.units, force_density_si)

    def set_equilibrium(self, density_lu, velocity_si):
        """Set every cell to equilibrium (Eq. 15).

        ``density_lu`` (nz, ny, nx) or scalar, lattice units; ``velocity_si``
        (nz, ny, nx, 3) or broadcastable, m/s.
        """
        nx, ny, nz = self.shape
        rho = equilibrium_density(density_lu, (nz, ny, nx))
        vel = np.broadcast_to(self.units.velocity_to_lu(np.asarray(velocity_si, float)),
                              (nz, ny, nx, 3))
        f = self._f if self.scheme == "pull" else np.empty((Q, nz, ny, nx),
                                                          _PRECISIONS[self.precision])
        set_equilibrium(f, np.ascontiguousarray(rho), np.ascontiguousarray(vel))
        if self.scheme == "aa":
            self._inplace.assign(f)
        if self.walls and self.step_count == 0:
            self._open_books()

    # ---- time stepping ---------------------------------------------------------------------
    def step(self, n=1):
        """Advance ``n`` lattice time steps.

        Lattices below ``SERIAL_CELLS`` cells run on one thread: there a parallel launch
        costs more than the work (measured ~10x slower on a loaded 2-core machine).
        """
        nx, ny, nz = self.shape
        with threads_for(nx * ny * nz):
            self._step(n)

    def _bulk_box(self):
        """``x0, x1, y0, y1``: the cells the bulk kernel answers for (the interior of the
        fluid rectangle; its perimeter is the wall pass's): it sums their particle forces,
        counts their unstable cells, and in place updates only them."""
        nx, ny, _ = self.shape
        i0, i1, j0, j1 = self._rect
        if not self.walls:
            return np.array([0, nx, 0, ny])
        xwall = "x" in self.walls
        return np.array([i0 + 1 if xwall else 0, i1 if xwall else nx, j0 + 1, j1])

    def _step(self, n):
        for _ in range(n):
            planned = self._plan_platen_step() if self.walls else None
            cells = self.fluid_cells()   # those of this step, before a platen covers some
            t0 = time.perf_counter()
            if self.scheme == "aa":
                collide_stream_in_place(self, self._bulk_box(), self._rect)
            else:
                collide_stream(self, len(self._centres) > 0, self._bulk_box(), self._rect)
            t1 = time.perf_counter()
            self.time_split["kernel"] += t1 - t0
            self._particle_force[self._src] = self._acc.sum(axis=0)
            if self.walls:
                self._book_wall_step(self._wacc.sum(axis=0), planned)
            self.time_split["forces"] += time.perf_counter() - t1
            self.step_count += 1
            check_stats(self._stats, self.step_count, self.mach_limit, self._populations,
                        cells)

    # ---- results --------------------------------------------------------------------------
    def particle_forces_si(self):
        """(N, 3) N: hydrodynamic force on each particle in the last step (Eq. 23)."""
        return self.units.force_to_si(self._particle_force[:, :3].copy())

    def particle_torques_si(self):
        """(N, 3) N m: hydrodynamic torque about each particle centre, last step (Eq. 24)."""
        return self.units.torque_to_si(self._particle_force[:, 3:].copy())

    def platen_forces_si(self):
        """(4, 3) N: fluid force on the x-min, x-max, y-min, y-max platens, last step.

        Relative to the reference pressure (the fluid at rest at the reference density
        exerts no force), from the momentum exchange of the bounce-back links, scaled by
        the platen's physical / lattice area (its lattice face spans whole cells).
        """
        return self.units.force_to_si(self._platen_books()[:, :3].copy())

    def _platen_books(self):
        """(4, 5) platen force and pore-pressure sums of the last step (lattice units)."""
        return self._platen_force

    def fluid_cells(self):
        """Index ``(slice_z, slice_y, slice_x)`` of the fluid cells between the platens."""
        i0, i1, j0, j1 = self._rect
        return (slice(None), slice(j0, j1 + 1), slice(i0, i1 + 1))

    def density_lu(self):
        """(nz, ny, nx) lattice density (reference 1)."""
        return moments(self._populations(), self._body_force)[0]

    def velocity_si(self):
        """(nz, ny, nx, 3) fluid velocity, m/s."""
        return self.units.velocity_to_si(moments(self._populations(), self._body_force)[1])

    def pressure_si(self):
        """(nz, ny, nx) pressure relative to the reference density, Pa."""
        return self.units.density_lu_to_pressure_si(self.density_lu())

    def fluid_mass_lu(self):
        """Lattice mass of the fluid inside the platens, ``rho dx^3`` units.

        Mass of the fluid cells minus the strip books of :mod:`lbm.walls` (the lattice
        fluid inside particles is included: the PSM keeps it on the lattice).
        """
        rho = self.density_lu()[self.fluid_cells()]
        return float(rho.sum() - self._strip.sum())

    def fluid_momentum_lu(self):
        """(3,) lattice momentum of the fluid cells inside the platens."""
        rho, u = moments(self._populations(), self._body_force)
        s = self.fluid_cells()
        return (rho[s][..., None] * u[s]).sum(axis=(0, 1, 2))

    def mean_pressure_si(self, inside_particles=False):
        """Mean pore pressure inside the platens relative to the reference, Pa.

        Cells are weighted by their fluid fraction ``1 - eps_1 - eps_2``; with
        ``inside_particles``, by their covering fraction ``eps_1 + eps_2`` instead: the
        pressure of the lattice fluid the PSM keeps inside the particles (Eq. 22 drives it at
        the solid velocity, but its density is free), 0 when no cell is covered.
        """
        s = self.fluid_cells()
        rho = self.density_lu()[s]
        eps = self._eps[(slice(None),) + s].astype(np.float64).sum(axis=0)
        weight = eps if inside_particles else 1.0 - eps
        total = weight.sum()
        return float(self.units.pressure_to_si(CS2 * ((rho - 1.0) * weight).sum() / total)
                     if total > 0.0 else 0.0)

    def solid_fraction(self):
        """(nz, ny, nx) total particle covering fraction of each cell."""
        return self._eps.astype(np.float64).sum(axis=0)

    # ---- checkpoint -----------------------------------------------------------------------
    #: checkpointed as they are; :meth:`state` adds the particles and their map
    _STATE_KEYS = ("_rect", "_strip", "_platen_lu", "_platen_v_lu", "_body_force",
                   "_particle_force", "_platen_force")
    _PARTICLE_KEYS = ("centres", "vels", "omegas", "radii")

    def state(self):
        """Checkpoint: dict of numpy arrays; :meth:`load_state` continues bit-identically.

        ``f`` is the (Q, nz, ny, nx) post-collision populations in either scheme;
        ``f_streamed`` says where an in-place run stood in its pair of steps. The particles
        (lattice units) are in the order they were given, and ``ids`` numbers them so.
        """
        d = {k.lstrip("_"): np.array(getattr(self, k), copy=True) for k in self._STATE_KEYS}
        d.update(zip(self._PARTICLE_KEYS, (a.copy() for a in self._particles_lu), strict=True))
        d["mapped_centres"] = self.mapping.mapped_centres(self._particles_lu[0])
        d["mappings"] = np.array(self.mapping.mappings)
        d["eps"] = self._eps.copy()
        d["ids"] = numbered_as_given(self._ids, self._src)
        d["f"] = np.array(self._populations(), copy=True)
        d["f_streamed"] = np.array(self.scheme == "aa" and self._inplace.streamed)
        d["step_count"] = np.array(self.step_count)
        return d

    def load_state(self, d):
        """Restore a :meth:`state` dict (same shape and precision, either scheme). The
        particles are mapped again, which gives the saved ``eps`` and ``ids``."""
        nx, ny, nz = self.shape
        dtype = _PRECISIONS[self.precision]
        if d["f"].shape != (Q, nz, ny, nx) or d["f"].dtype != dtype:
            raise ValueError(f"state populations {d['f'].shape} {d['f'].dtype} do not match "
                             f"this solver {(Q, nz, ny, nx)} {np.dtype(dtype)}")
        if self.scheme == "aa":
            self._inplace.assign(d["f"], streamed=bool(d.get("f_streamed", False)))
        else:
            self._f[...] = d["f"]
        restore_particles(self, d)
        for k in self._STATE_KEYS:
            setattr(self, k, np.array(d[k.lstrip("_")], copy=True))
        self.step_count = int(d["step_count"])
