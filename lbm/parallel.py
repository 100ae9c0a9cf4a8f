"""The D3Q15 lattice decomposed into blocks over MPI ranks (mpi4py), fully periodic fluid + PSM.

Decomposition
-------------
The global lattice ``(nx, ny, nz)`` is cut into ``px x py`` blocks in x and y; z stays whole
and periodic on every rank. The default is ``py = ranks, px = 1`` (y only): a y face is
``Q * nz`` runs of ``nx`` contiguous values, an x face is ``Q * nz * ny`` single values, so y
faces pack faster. Block sizes differ by at most one cell. Each rank stores its block plus
one ghost layer per *decomposed* face (an axis with one block has no ghost layer and uses
the kernel's own periodic wrap)::

    f[q, z, j, i],  j = 0 .. nyo + 1 (ghost, owned rows 1..nyo, ghost),  same for i if px > 1

One step
--------
1. Halo exchange. The pull kernel reads, for an owned cell next to a face, only the
   populations that cross that face: into the lower y ghost the five with ``e_y = +1``,
   into the upper one the five with ``e_y = -1`` (likewise in x). Only those 5 of the 15
   populations are sent (a third of the bytes of a full exchange; the packing cost scales
   with the bytes too). Buffers are contiguous ``(5, nz, n_face)`` arrays, exchanged with
   ``Irecv``/``Isend`` + ``Waitall``. x faces are exchanged first over the whole local y
   range; y faces then over the whole local x range, ghosts included, which fills the
   corner ghosts that the diagonal populations need.
2. The unmodified fused kernel (:func:`lbm.kernels.bgk.bgk_step` or
   :func:`lbm.kernels.psm.psm_step`) runs on the local array. Its periodic wrap pulls
   wrong data only into the ghost layers, which step 1 refreshes before they are read.
3. Optional body force, swap, global instability check (``Allreduce`` of the per-plane
   statistics, every ``check_every`` steps; ghost rows take part, they only hold
   collided mixtures of valid populations).

Every owned cell does exactly the arithmetic of the serial solver, so the fluid is
bit-identical to :class:`lbm.solver.FluidSolver` (measured: ``tests/lbm/test_parallel.py``).
One exception, with particles and x decomposed: the kernel collides a whole row (z, y) with
the PSM formula as soon as one of its cells is solid, and fluid cells give the BGK value only
up to fast-math reassociation (1 ulp). An x face cuts rows, so a fluid cell whose serial row
holds a solid but whose local part of the row does not takes the BGK path here (measured
1.3e-17 absolute, 3e-15 of the largest population, after 200 steps on 2 x 2 ranks).

Particles (PSM)
---------------
Every rank receives all particles (same SI arrays on every rank: the DEM side holds them
anyway). A rank maps the periodic images of the particles that reach its block *including
its ghost layers*, in local coordinates (``centre - block offset``, no minimum image on
decomposed axes: each image carries its own centre, so torque arms are exact). Forces are
summed only over the rank's owned cells (the kernel's ``force_box``), image sums are
folded back into their particle, and one ``Allreduce`` (when the forces are read, so a
collective call) gives every rank the full force and torque: a particle straddling a face
gets every cell once, never twice. The reduction order differs from the serial one, so
forces agree to round-off (measured <= 2.4e-15 of the largest), not bitwise. With particle
positions that are not exact binary fractions, ``centre - offset`` may round differently
from the serial minimum image and change a solid velocity in the last bit (the test's
generic-position case, fp32 storage, still came out bit-identical).

Not implemented
---------------
Moving platens (``walls``) across block faces: :class:`ParallelFluid` raises
``NotImplementedError`` for any ``walls`` other than False; use
:class:`lbm.solver.FluidSolver` (one rank, numba threads) for runs with platens.
"""

from __future__ import annotations

import time

import numpy as np

from lbm.diagnostics import LatticeInstability, check_stats
from lbm.fields import add_body_force, moments, set_equilibrium
from lbm.kernels.bgk import bgk_step
from lbm.kernels.psm import psm_step
from lbm.lattice import CS2, E, Q
from lbm.solids import map_spheres
from lbm.solver import FORCE_CHUNKS, MAGIC, particles_to_lu, threads_for

_PRECISIONS = {"fp64": np.float64, "fp32": np.float32}
_HALF_DIAG = 0.5 * np.sqrt(3.0)
#: populations that cross a face moving in +axis / -axis (axis 0 = x, 1 = y)
CROSS_PLUS = tuple(tuple(int(q) for q in np.flatnonzero(E[:, a] == 1)) for a in range(2))
CROSS_MINUS = tuple(tuple(int(q) for q in np.flatnonzero(E[:, a] == -1)) for a in range(2))

# message tags: populations travelling towards +x, -x, +y, -y
_TAG = {(0, 1): 10, (0, -1): 11, (1, 1): 12, (1, -1): 13}


def block_range(n, parts, index):
    """``(start, stop)`` of block ``index`` of ``n`` cells cut into ``parts`` near-equal blocks."""
    base, extra = divmod(int(n), int(parts))
    start = index * base + min(index, extra)
    return start, start + base + (1 if index < extra else 0)


def default_dims(ranks, shape):
    """``(px, py)``: y only (``(1, ranks)``) while every y block keeps at least 8 rows, else the
    most square split of ``ranks`` whose blocks are closest to the lattice's aspect ratio."""
    nx, ny = int(shape[0]), int(shape[1])
    if ny // ranks >= 8 or ranks == 1:
        return 1, ranks
    best = None
    for px in range(1, ranks + 1):
        if ranks % px:
            continue
        py = ranks // px
        score = abs(np.log((nx / px) / (ny / py)))
        if best is None or score < best[0]:
            best = (score, px, py)
    return best[1], best[2]


class ParallelFluid:
    """Periodic D3Q15 fluid (BGK/TRT, PSM spheres) decomposed over the ranks of ``comm``.

    Call every method collectively (all ranks, same arguments). Arguments and results
    follow :class:`lbm.solver.FluidSolver` (SI unless ``_lu``; global arrays indexed
    ``[z, y, x]``).

    Parameters
    ----------
    shape : (nx, ny, nz)
        Global lattice size.
    units : lbm.units.UnitConverter
    comm : mpi4py communicator, default ``MPI.COMM_WORLD``
    dims : (px, py) or None
        Blocks along x and y; ``px * py`` must equal the communicator size. Default
        :func:`default_dims`.
    origin, precision, mach_limit, collision
        As in :class:`lbm.solver.FluidSolver`.
    walls : False
        Only a fully periodic lattice is implemented; anything else raises
        ``NotImplementedError``.
    check_every : int
        Steps between global instability checks (each is one small ``Allreduce``).
    """

    def __init__(self, shape, units, comm=None, dims=None, origin=(0.0, 0.0, 0.0),
                 precision="fp64", walls=False, mach_limit=0.3, collision="bgk", check_every=1):
        if walls not in (False, "", None):
            raise NotImplementedError(
                f"ParallelFluid: walls={walls!r} is not implemented (moving platens across "
                "block faces); use walls=False, or lbm.solver.FluidSolver on one rank for "
                "runs with platens")
        if precision not in _PRECISIONS:
            raise ValueError(f"precision must be 'fp64' or 'fp32', got {precision!r}")
        if collision not in ("bgk", "trt"):
            raise ValueError(f"collision must be 'bgk' or 'trt', got {collision!r}")
        if comm is None:
            from mpi4py import MPI
            comm = MPI.COMM_WORLD
        nx, ny, nz = (int(n) for n in shape)
        if min(nx, ny, nz) < 3:
            raise ValueError(f"shape {shape} must have at least 3 cells per axis")
        size = comm.Get_size()
        px, py = (int(d) for d in (dims or default_dims(size, (nx, ny, nz))))
        if px * py != size:
            raise ValueError(f"dims {px} x {py} = {px * py} blocks for {size} ranks")
        if nx // px < 2 or ny // py < 2:
            raise ValueError(f"dims {px} x {py} leave blocks under 2 cells on {shape}; "
                             "use fewer ranks or a larger lattice")
        self.shape = (nx, ny, nz)
        self.units = units
        self.origin = np.asarray(origin, dtype=np.float64)
        self.precision = precision
        self.mach_limit = float(mach_limit)
        self.collision = collision
        self.check_every = int(check_every)
        self.dims = (px, py)
        self.comm = comm.Create_cart([py, px], periods=[True, True], reorder=False)
        self.rank = self.comm.Get_rank()
        cy, cx = self.comm.Get_coords(self.rank)
        self.coords = (cx, cy)
        # per axis (x, y): offset of the first owned cell, owned count, ghost width
        x0, x1 = block_range(nx, px, cx)
        y0, y1 = block_range(ny, py, cy)
        self.offset = (x0, y0)
        self.owned = (x1 - x0, y1 - y0)
        self.ghost = (1 if px > 1 else 0, 1 if py > 1 else 0)
        gx, gy = self.ghost
        self.local_shape = (self.owned[0] + 2 * gx, self.owned[1] + 2 * gy, nz)
        # neighbours along each axis: (lower, upper); Cart dims are (y, x)
        self._nbr = {0: self.comm.Shift(1, 1), 1: self.comm.Shift(0, 1)}
        tau = units.tau
        self._omega_m = 1.0 / tau if collision == "bgk" else 1.0 / (0.5 + MAGIC / (tau - 0.5))
        lnx, lny, _ = self.local_shape
        dtype = _PRECISIONS[precision]
        self._f = np.zeros((Q, nz, lny, lnx), dtype)
        self._g = np.zeros_like(self._f)
        self._eps = np.zeros((2, nz, lny, lnx), np.float32)
        self._ids = np.full((2, nz, lny, lnx), -1, np.int32)
        self._stats = np.zeros((nz, 3))
        self._period = np.array([0.0 if px > 1 else nx, 0.0 if py > 1 else ny, nz])
        self._force_box = np.array([gx, gx + self.owned[0], gy, gy + self.owned[1]],
                                   dtype=np.int64)
        self._body_force = np.zeros(3)
        self._make_buffers()
        self._set_particle_arrays(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                                  np.zeros(0))
        self.step_count = 0
        self.time_split = {"halo": 0.0, "halo_wait": 0.0, "kernel": 0.0, "forces": 0.0,
                           "mapping": 0.0, "check": 0.0}

    # ---- geometry helpers -----------------------------------------------------------------
    @property
    def owned_slice(self):
        """Index ``(slice_z, slice_y, slice_x)`` of the owned cells in the local arrays."""
        gx, gy = self.ghost
        return (slice(None), slice(gy, gy + self.owned[1]), slice(gx, gx + self.owned[0]))

    @property
    def global_slice(self):
        """Index ``(slice_z, slice_y, slice_x)`` of this rank's owned cells in a global array."""
        (x0, y0), (mx, my) = self.offset, self.owned
        return (slice(None), slice(y0, y0 + my), slice(x0, x0 + mx))

    def _local_index(self, axis):
        """Global indices (periodic) of the local cells along ``axis`` (0 = x, 1 = y)."""
        g, off, n = self.ghost[axis], self.offset[axis], self.shape[axis]
        return (np.arange(-g, self.owned[axis] + g) + off) % n

    def halo_bytes_per_step(self):
        """Bytes this rank sends per step (= receives): 5 populations per decomposed face."""
        lnx, lny, nz = self.local_shape
        item = self._f.itemsize
        b = 0
        if self.ghost[0]:
            b += 2 * len(CROSS_PLUS[0]) * nz * lny * item
        if self.ghost[1]:
            b += 2 * len(CROSS_PLUS[1]) * nz * lnx * item
        return b

    # ---- halo exchange --------------------------------------------------------------------
    def _make_buffers(self):
        lnx, lny, nz = self.local_shape
        dtype = self._f.dtype
        self._buf = {}
        for axis in (0, 1):
            if not self.ghost[axis]:
                continue
            face = lny if axis == 0 else lnx
            for sign in (1, -1):
                n = len(CROSS_PLUS[axis])
                self._buf[axis, sign] = (np.empty((n, nz, face), dtype),
                                         np.empty((n, nz, face), dtype))

    def _face(self, f, axis, index):
        """View ``f[:, :, :, index]`` (axis 0) or ``f[:, :, index, :]`` (axis 1)."""
        return f[:, :, :, index] if axis == 0 else f[:, :, index, :]

    def exchange(self, f=None):
        """Refresh the ghost layers of ``f`` (default: the current populations)."""
        f = self._f if f is None else f
        for axis in (0, 1):
            if self.ghost[axis]:
                self._exchange_axis(f, axis)

    def _exchange_axis(self, f, axis):
        """Send the populations leaving the owned block through both faces of ``axis``."""
        lower, upper = self._nbr[axis]
        m = self.owned[axis]
        # moving +axis: from the top owned layer (index m) into the neighbour's lower ghost (0)
        # moving -axis: from the bottom owned layer (index 1) into the neighbour's upper ghost
        plan = {1: (CROSS_PLUS[axis], m, 0, upper, lower),
                -1: (CROSS_MINUS[axis], 1, m + 1, lower, upper)}
        t0 = time.perf_counter()
        reqs = []
        for sign, (_, _, _, _, src) in plan.items():
            reqs.append(self.comm.Irecv(self._buf[axis, sign][1], source=src,
                                        tag=_TAG[axis, sign]))
        for sign, (qs, layer, _, dest, _) in plan.items():
            send = self._buf[axis, sign][0]
            face = self._face(f, axis, layer)
            for k, q in enumerate(qs):
                send[k] = face[q]
            reqs.append(self.comm.Isend(send, dest=dest, tag=_TAG[axis, sign]))
        t1 = time.perf_counter()
        from mpi4py import MPI
        MPI.Request.Waitall(reqs)
        t2 = time.perf_counter()
        for sign, (qs, _, ghost, _, _) in plan.items():
            recv = self._buf[axis, sign][1]
            face = self._face(f, axis, ghost)
            for k, q in enumerate(qs):
                face[q] = recv[k]
        self.time_split["halo_wait"] += t2 - t1
        self.time_split["halo"] += time.perf_counter() - t0

    # ---- set-up ---------------------------------------------------------------------------
    def set_equilibrium(self, density_lu, velocity_si):
        """Equilibrium everywhere from *global* fields (``(nz, ny, nx)`` / ``(nz, ny, nx, 3)``,
        or anything broadcastable to them, e.g. scalars)."""
        nx, ny, nz = self.shape
        lnx, lny, _ = self.local_shape
        ix, iy = self._local_index(0), self._local_index(1)
        rho = np.broadcast_to(np.asarray(density_lu, float), (nz, ny, nx))
        vel = np.broadcast_to(self.units.velocity_to_lu(np.asarray(velocity_si, float)),
                              (nz, ny, nx, 3))
        rho_l = np.ascontiguousarray(rho[:, iy][:, :, ix])
        vel_l = np.ascontiguousarray(vel[:, iy][:, :, ix])
        set_equilibrium(self._f, rho_l, vel_l)

    def set_populations(self, f_global):
        """Load *global* shifted populations ``(Q, nz, ny, nx)`` (ghosts filled too)."""
        ix, iy = self._local_index(0), self._local_index(1)
        self._f[...] = np.asarray(f_global)[:, :, iy][:, :, :, ix]

    def set_body_force(self, force_density_si):
        """Uniform body force per unit volume, N/m^3, shape (3,)."""
        u = self.units
        self._body_force = u.force_to_lu(np.asarray(force_density_si, float) * u.dx**3)

    def set_particles(self, positions, velocities, omegas, radii):
        """All particles (SI (N,3), (N,3), (N,3), (N,), the same on every rank); maps the images
        that reach this rank's block and ghosts."""
        t0 = time.perf_counter()
        # the same conversion as FluidSolver.set_particles, so the centres are identical
        self._set_particle_arrays(*particles_to_lu(self.units, self.origin, positions,
                                                   velocities, omegas, radii))
        self.time_split["mapping"] += time.perf_counter() - t0

    def _set_particle_arrays(self, centres, vels, omegas, radii):
        n = len(centres)
        self.n_particles = n
        src = np.arange(n)
        cen = np.array(centres, dtype=np.float64).reshape(n, 3)
        reach = np.asarray(radii, float) + _HALF_DIAG
        for axis in (0, 1):
            if not self.ghost[axis]:
                continue
            length = self.shape[axis]
            lo = self.offset[axis] - 1                     # first local cell (a ghost)
            hi = self.offset[axis] + self.owned[axis]      # last local cell (a ghost)
            keep_src, keep_cen = [], []
            for k in (-1, 0, 1):
                c = cen.copy()
                c[:, axis] = cen[:, axis] + k * length
                hit = (c[:, axis] + reach[src] > lo) & (c[:, axis] - reach[src] < hi)
                keep_src.append(src[hit])
                keep_cen.append(c[hit])
            src = np.concatenate(keep_src)
            cen = np.concatenate(keep_cen)
            cen[:, axis] -= lo                              # local coordinates
        self._src = np.ascontiguousarray(src)
        self._centres = np.ascontiguousarray(cen)
        self._vels = np.ascontiguousarray(np.asarray(vels, float).reshape(n, 3)[src])
        self._omegas = np.ascontiguousarray(np.asarray(omegas, float).reshape(n, 3)[src])
        self._radii = np.ascontiguousarray(np.asarray(radii, float).reshape(n)[src])
        self._acc = np.zeros((min(self.shape[2], FORCE_CHUNKS), len(src), 6))
        self._particle_force = np.zeros((n, 6))
        self._partial_force = self._particle_force
        self._forces_reduced = True
        periodic = np.array([not self.ghost[0], not self.ghost[1], True])
        map_spheres(self._centres, self._radii, periodic, self._eps, self._ids)

    # ---- time stepping ---------------------------------------------------------------------
    def step(self, n=1):
        """Advance ``n`` steps (collective). Small blocks run on one numba thread, as in
        :meth:`lbm.solver.FluidSolver.step`."""
        lnx, lny, nz = self.local_shape
        with threads_for(lnx * lny * nz):
            self._step(n)

    def _step(self, n):
        tau = self.units.tau
        ts = self.time_split
        for _ in range(n):
            self.exchange(self._f)
            t0 = time.perf_counter()
            if self.n_particles:
                psm_step(self._f, self._g, tau, self._omega_m, self._eps, self._ids,
                         self._centres, self._vels, self._omegas, self._period,
                         self._force_box, self._acc, self._stats)
            else:
                bgk_step(self._f, self._g, 1.0 / tau, self._omega_m, self._stats)
            if self._body_force.any():
                add_body_force(self._g, self._body_force)
            self._f, self._g = self._g, self._f
            t1 = time.perf_counter()
            ts["kernel"] += t1 - t0
            if self.n_particles:
                self._fold_forces()
            t2 = time.perf_counter()
            ts["forces"] += t2 - t1
            self.step_count += 1
            if self.check_every > 0 and self.step_count % self.check_every == 0:
                self._check()
            ts["check"] += time.perf_counter() - t2

    def _fold_forces(self):
        """Fold this rank's image sums into its particles; the sum over ranks is taken when
        the forces are read (:meth:`_reduced_forces`), so steps without a read need no
        collective call."""
        part = np.zeros((self.n_particles, 6))
        np.add.at(part, self._src, self._acc.sum(axis=0))
        self._partial_force = part
        self._forces_reduced = False

    def _reduced_forces(self):
        """(N, 6) full force/torque of the last step: one ``Allreduce`` (collective)."""
        if not self._forces_reduced:
            from mpi4py import MPI
            t0 = time.perf_counter()
            self.comm.Allreduce(MPI.IN_PLACE, self._partial_force, op=MPI.SUM)
            self._particle_force = self._partial_force
            self._forces_reduced = True
            self.time_split["forces"] += time.perf_counter() - t0
        return self._particle_force

    def _check(self):
        """Global instability check; every rank raises if any rank's statistics are bad."""
        from mpi4py import MPI
        st = self._stats
        finite = bool(np.isfinite(st).all())
        mine = np.array([-st[:, 0].min() if finite else np.inf,
                         st[:, 1].max() if finite else np.inf, 0.0 if finite else 1.0])
        glob = np.empty(3)
        self.comm.Allreduce(mine, glob, op=MPI.MAX)
        rmin, u2max, bad = -glob[0], glob[1], glob[2]
        if bad == 0.0 and rmin > 0.0 and u2max <= (self.mach_limit**2) * CS2:
            return
        check_stats(st, self.step_count, self.mach_limit, self._f)   # raises on the culprit
        raise LatticeInstability(f"step {self.step_count}: the lattice became unstable on "
                                 f"another rank (rank {self.rank} is clean)")

    # ---- results --------------------------------------------------------------------------
    def particle_forces_si(self):
        """(N, 3) N: full hydrodynamic force on each particle, last step (all ranks)."""
        return self.units.force_to_si(self._reduced_forces()[:, :3].copy())

    def particle_torques_si(self):
        """(N, 3) N m: full hydrodynamic torque on each particle, last step (all ranks)."""
        return self.units.torque_to_si(self._reduced_forces()[:, 3:].copy())

    def particle_forces_lu(self):
        """(N, 6) lattice force and torque (what the kernel sums), last step (collective)."""
        return self._reduced_forces().copy()

    def _owned_moments(self):
        rho, u = moments(self._f, self._body_force)
        s = self.owned_slice
        return rho[s], u[s]

    def fluid_mass_lu(self):
        """Global lattice mass (``Allreduce`` of the owned cells' sums)."""
        from mpi4py import MPI
        rho, _ = self._owned_moments()
        return float(self.comm.allreduce(float(rho.sum()), op=MPI.SUM))

    def fluid_momentum_lu(self):
        """(3,) global lattice momentum (``Allreduce``)."""
        from mpi4py import MPI
        rho, u = self._owned_moments()
        mine = (rho[..., None] * u).sum(axis=(0, 1, 2))
        out = np.empty(3)
        self.comm.Allreduce(mine, out, op=MPI.SUM)
        return out

    def gather(self, local, root=0):
        """Assemble a global ``(..., nz, ny, nx)`` array on ``root`` from each rank's owned part
        of ``local`` (``(..., nz, lny, lnx)``); None on the other ranks."""
        s = (Ellipsis,) + self.owned_slice[1:]
        mine = np.ascontiguousarray(local[s])
        parts = self.comm.gather((self.offset, mine), root=root)
        if self.rank != root:
            return None
        nx, ny, _ = self.shape
        out = np.empty(mine.shape[:-2] + (ny, nx), mine.dtype)
        for (x0, y0), a in parts:
            out[..., y0:y0 + a.shape[-2], x0:x0 + a.shape[-1]] = a
        return out

    def gather_populations(self, root=0):
        """Global ``(Q, nz, ny, nx)`` populations on ``root`` (None elsewhere)."""
        return self.gather(self._f, root)

    def gather_density_lu(self, root=0):
        """Global ``(nz, ny, nx)`` density on ``root``."""
        return self.gather(moments(self._f, self._body_force)[0], root)

    def gather_velocity_si(self, root=0):
        """Global ``(nz, ny, nx, 3)`` velocity (m/s) on ``root``."""
        u = moments(self._f, self._body_force)[1]
        g = self.gather(np.moveaxis(u, -1, 0), root)
        return None if g is None else self.units.velocity_to_si(np.moveaxis(g, 0, -1))
