"""The D3Q15 lattice decomposed into blocks over MPI ranks (mpi4py): fluid, PSM spheres, platens.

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
3. Optional body force, swap, global instability check (``Allreduce`` of the number of
   unstable cells, every ``check_every`` steps). The kernels count the unstable cells among
   the owned fluid cells only (the ``box`` of the bulk kernel and the owned perimeter cells), never
   the ghost layers, whose periodic wrap pulls wrong data; a rank that owns no fluid cells
   contributes nothing.

Every owned cell does exactly the arithmetic of the serial solver, so the fluid is
bit-identical to :class:`lbm.solver.FluidSolver` (measured: ``tests/lbm/test_parallel.py``).
(Wall pass and platen moves after step 2: see "Platens" below.)
One exception, with particles and x decomposed: the kernel collides a whole row (z, y) with
the PSM formula as soon as one of its cells is solid, and fluid cells give the BGK value only
up to fast-math reassociation (1 ulp). An x face cuts rows, so a fluid cell whose serial row
holds a solid but whose local part of the row does not takes the BGK path here (measured
1.3e-17 absolute, 3e-15 of the largest population, after 200 steps on 2 x 2 ranks).

In place (``scheme="aa"``, y blocks only)
-----------------------------------------
The in-place storage of :mod:`lbm.inplace` on the local block. An even step reads and
writes each owned cell's own slots: no exchange. An odd step reads the incoming populations
of the cells next to a face from the ghost layer and writes their outgoing ones into it, so
it sits between two exchanges of the same five direction arrays per face: before it, the
ghost layer receives the neighbour's boundary layer (the swapped layout keeps ``C_q`` in
direction array ``-q``, so the arrays sent are the opposites of the pull ones); after it,
the ghost layer goes back to the neighbour, whose boundary cells read it in the next (even)
step. The bytes per two steps are those of the pull scheme. Platens: the wall pass of
:mod:`lbm.inplace_walls` on the owned cells (``window``); node covering goes through the
pull layout with a full exchange, as above. Tested against the serial in-place solver
(``tests/lbm/mpi_walls_check.py --scheme aa``).

Particles (PSM)
---------------
Every rank receives all particles (same SI arrays on every rank: the DEM side holds them
anyway). A rank maps the periodic images of the particles that reach its block *including
its ghost layers*, in local coordinates (``centre - block offset``, no minimum image on
decomposed axes: each image carries its own centre, so torque arms are exact). Forces are
summed only over the rank's owned cells (the kernel's ``box``), image sums are
folded back into their particle, and one ``Allreduce`` (when the forces are read, so a
collective call) gives every rank the full force and torque: a particle straddling a face
gets every cell once, never twice. The reduction order differs from the serial one, so
forces agree to round-off (measured <= 2.4e-15 of the largest), not bitwise. With particle
positions that are not exact binary fractions, ``centre - offset`` may round differently
from the serial minimum image and change a solid velocity in the last bit (the test's
generic-position case, fp32 storage, still came out bit-identical).

Platens
-------
With ``walls`` the four moving platens of :mod:`lbm.walls` cut across any block. Their
geometry (positions, velocities, the fluid rectangle ``_rect`` in global indices) is the
same on every rank and evolves by the serial code (:class:`lbm.platen_motion.PlatenMotion`);
each rank runs the unmodified wall pass and node covering on its owned cells only (the
``window`` argument of :func:`lbm.walls.wall_step` / :func:`lbm.walls.move_rectangle`, with
the rectangle shifted to local indices). The pass pulls only the populations that cross a
face, so the ordinary halo serves it, corners included. Covering or uncovering cells (a
platen crossing a cell centre, known to all ranks at once) refills a cell from its neighbour
towards the fluid, possibly across a block face: x platens move first, then y platens,
each after a full (all ``Q``) halo exchange and an ``Allreduce`` of the pore density next to
each platen (summed in global cell order, so every decomposition refills as the serial
solver's two passes do, :meth:`lbm.platen_motion.PlatenMotion._move_rectangle`). Each rank
keeps its share of the strip books (rank 0 also the initial strips) and of the platen
forces: the books are summed when read (``fluid_mass_lu``), the platen forces in the same
``Allreduce`` as the particle forces. Measured (``tests/lbm/mpi_walls_check.py``, 200
steps, platens crossing 1-2 cells each): bit-identical populations on 1 x 2 and 1 x 4
ranks, within 8e-17 (6e-16 of the largest) on 2 x 2 and 4 x 1; books, pressure and forces
within 5e-16 relative. :meth:`ParallelFluid.state` is a *global* checkpoint (gathered on
rank 0, the format of :meth:`lbm.solver.FluidSolver.state`), so a run restarts on any
number of ranks, or serially.
"""

from __future__ import annotations

import time

import numpy as np

from lbm.diagnostics import LatticeInstability, check_stats, speed_limit_u2
from lbm.fields import moments, set_equilibrium
from lbm.inplace import InPlacePopulations
from lbm.kernels.stores import full_on_line
from lbm.lattice import CS2, OPP, E, Q
from lbm.platen_motion import PlatenMotion
from lbm.solids import MappingReuse, map_spheres, numbered_as_given, row_order
from lbm.solver import (
    _WALLS,
    FORCE_CHUNKS,
    MAGIC,
    body_force_to_lu,
    collide_stream,
    collide_stream_in_place,
    equilibrium_density,
    particles_to_lu,
    restore_particles,
    threads_for,
)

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


class ParallelFluid(PlatenMotion):
    """D3Q15 fluid (BGK/TRT, PSM spheres, platens) decomposed over the ranks of ``comm``.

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
    origin, precision, mach_limit, collision, remap_distance_lu
        As in :class:`lbm.solver.FluidSolver`. Every rank decides whether to map again from
        all the particles, as the serial solver does, so the ranks and a serial run map at
        the same steps.
    walls : True, False, "xy" or "y"
        As in :class:`lbm.solver.FluidSolver` (see "Platens" in the module docstring).
    check_every : int
        Steps between global instability checks (each is one small ``Allreduce``). A check
        reads the counts of its own step: a NaN, which stays, is caught at the next check,
        a speed over the limit in a step between two checks is not (the default, 1, checks
        every step).
    scheme : "pull" or "aa"
        Population storage, as in :class:`lbm.solver.FluidSolver` (whose default is "aa";
        here "pull", which takes any blocks); "aa" (in place) needs a decomposition along y
        only (``dims = (1, N)``, the default then). See "In place" in the module notes.
    """

    def __init__(self, shape, units, comm=None, dims=None, origin=(0.0, 0.0, 0.0),
                 precision="fp64", walls=False, mach_limit=0.3, collision="bgk", check_every=1,
                 scheme="pull", remap_distance_lu=0.0):
        if walls not in _WALLS:
            raise ValueError(f"walls must be True, False, 'xy' or 'y', got {walls!r}")
        if precision not in _PRECISIONS:
            raise ValueError(f"precision must be 'fp64' or 'fp32', got {precision!r}")
        if collision not in ("bgk", "trt"):
            raise ValueError(f"collision must be 'bgk' or 'trt', got {collision!r}")
        if scheme not in ("aa", "pull"):
            raise ValueError(f"scheme must be 'aa' or 'pull', got {scheme!r}")
        if comm is None:
            from mpi4py import MPI
            comm = MPI.COMM_WORLD
        nx, ny, nz = (int(n) for n in shape)
        if min(nx, ny, nz) < 3:
            raise ValueError(f"shape {shape} must have at least 3 cells per axis")
        size = comm.Get_size()
        if dims is None:
            dims = (1, size) if scheme == "aa" else default_dims(size, (nx, ny, nz))
        px, py = (int(d) for d in dims)
        if scheme == "aa" and px > 1:
            raise ValueError(f"scheme 'aa' decomposes y only: dims must be (1, {size}), got "
                             f"({px}, {py}); use scheme 'pull' for x blocks")
        if px * py != size:
            raise ValueError(f"dims {px} x {py} = {px * py} blocks for {size} ranks")
        if nx // px < 2 or ny // py < 2:
            raise ValueError(f"dims {px} x {py} leave blocks under 2 cells on {shape}; "
                             "use fewer ranks or a larger lattice")
        self.shape = (nx, ny, nz)
        self.units = units
        self.origin = np.asarray(origin, dtype=np.float64)
        self.precision = precision
        speed_limit_u2(mach_limit)  # ValueError unless 0 < mach_limit <= 1
        self.mach_limit = float(mach_limit)
        self.collision = collision
        self.walls = _WALLS[walls]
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
        self.scheme = scheme
        if scheme == "aa":
            self._inplace = InPlacePopulations((nz, lny, lnx), dtype)
        else:
            self._f = full_on_line((Q, nz, lny, lnx), dtype, 0)
            self._g = full_on_line((Q, nz, lny, lnx), dtype, 0)
        self._dtype = np.dtype(dtype)
        self._eps = full_on_line((2, nz, lny, lnx), np.float32, 0)
        self._ids = full_on_line((2, nz, lny, lnx), np.int32, -1)
        self.mapping = MappingReuse(remap_distance_lu)
        self._stats = np.zeros(nz)
        # periodic (minimum image) only along whole axes without platens
        self._period = np.array([0.0 if px > 1 or "x" in self.walls else nx,
                                 0.0 if py > 1 or "y" in self.walls else ny, nz])
        # local index = global index - shift; the owned cells in local indices
        self._shift = np.array([x0 - gx, x0 - gx, y0 - gy, y0 - gy], dtype=np.int64)
        self._cell_shift = self._shift[0::2].copy()
        self._window = np.array([gx, gx + self.owned[0], gy, gy + self.owned[1]],
                                dtype=np.int64)
        self._wacc = np.zeros((nz, 4, 6))
        self._body_force = np.zeros(3)
        self._buf = {}
        self._set_particle_arrays(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                                  np.zeros(0))
        self.step_count = 0
        self.time_split = {"halo": 0.0, "halo_wait": 0.0, "kernel": 0.0, "forces": 0.0,
                           "mapping": 0.0, "check": 0.0}
        self._keeps_books = self.rank == 0
        self._init_platens()
        self._platen_force_total = np.zeros((4, 5))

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
        item = self._dtype.itemsize
        b = 0
        if self.ghost[0]:
            b += 2 * len(CROSS_PLUS[0]) * nz * lny * item
        if self.ghost[1]:
            b += 2 * len(CROSS_PLUS[1]) * nz * lnx * item
        return b

    # ---- halo exchange --------------------------------------------------------------------
    def _buffers(self, axis, sign, n):
        """(send, receive) buffers ``(n, nz, face)`` of one face, made on first use."""
        key = (axis, sign, n)
        if key not in self._buf:
            lnx, lny, nz = self.local_shape
            face = lny if axis == 0 else lnx
            self._buf[key] = (np.empty((n, nz, face), self._dtype),
                              np.empty((n, nz, face), self._dtype))
        return self._buf[key]

    def _face(self, f, axis, index):
        """View ``f[:, :, :, index]`` (axis 0) or ``f[:, :, index, :]`` (axis 1)."""
        return f[:, :, :, index] if axis == 0 else f[:, :, index, :]

    def exchange(self, f=None, full=False, mode="pull"):
        """Refresh the ghost layers of ``f`` (default: the current pull-scheme populations):
        the populations the next step pulls across the faces, or all ``Q`` of them (``full``,
        for reading whole ghost cells, e.g. their density). ``mode`` "aa_forward" /
        "aa_reverse": the two exchanges around an odd in-place step (module notes)."""
        f = self._f if f is None else f
        for axis in (0, 1):
            if self.ghost[axis]:
                self._exchange_axis(f, axis, full, mode)

    def _exchange_axis(self, f, axis, full=False, mode="pull"):
        """Send the populations leaving the owned block through both faces of ``axis``
        (``mode`` "pull"/"aa_forward"), or those an odd in-place step wrote into the ghost
        layers back to their owners (``mode`` "aa_reverse")."""
        lower, upper = self._nbr[axis]
        m = self.owned[axis]
        # per sign: (direction arrays, layer sent, layer received into, to, from)
        # pull, moving +axis: from the top owned layer (index m) into the neighbour's lower
        # ghost (0); moving -axis: from the bottom owned layer (1) into its upper ghost
        every = tuple(range(Q))
        plus = every if full else CROSS_PLUS[axis]
        minus = every if full else CROSS_MINUS[axis]
        if mode == "pull":
            plan = {1: (plus, m, 0, upper, lower), -1: (minus, 1, m + 1, lower, upper)}
        elif mode == "aa_forward":     # the swapped layout keeps C_q in direction array -q
            plan = {1: (tuple(OPP[q] for q in plus), m, 0, upper, lower),
                    -1: (tuple(OPP[q] for q in minus), 1, m + 1, lower, upper)}
        else:                          # aa_reverse: ghost layer -> the owner's boundary layer
            plan = {1: (plus, m + 1, 1, upper, lower), -1: (minus, 0, m, lower, upper)}
        t0 = time.perf_counter()
        reqs = []
        for sign, (qs, _, _, _, src) in plan.items():
            reqs.append(self.comm.Irecv(self._buffers(axis, sign, len(qs))[1], source=src,
                                        tag=_TAG[axis, sign]))
        for sign, (qs, layer, _, dest, _) in plan.items():
            send = self._buffers(axis, sign, len(qs))[0]
            face = self._face(f, axis, layer)
            for k, q in enumerate(qs):
                send[k] = face[q]
            reqs.append(self.comm.Isend(send, dest=dest, tag=_TAG[axis, sign]))
        t1 = time.perf_counter()
        from mpi4py import MPI
        MPI.Request.Waitall(reqs)
        t2 = time.perf_counter()
        for sign, (qs, _, ghost, _, _) in plan.items():
            recv = self._buffers(axis, sign, len(qs))[1]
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
        rho = equilibrium_density(density_lu, (nz, ny, nx))
        vel = np.broadcast_to(self.units.velocity_to_lu(np.asarray(velocity_si, float)),
                              (nz, ny, nx, 3))
        rho_l = np.ascontiguousarray(rho[:, iy][:, :, ix])
        vel_l = np.ascontiguousarray(vel[:, iy][:, :, ix])
        f = self._f if self.scheme == "pull" else np.empty((Q,) + rho_l.shape, self._dtype)
        set_equilibrium(f, rho_l, vel_l)
        if self.scheme == "aa":
            self._inplace.assign(f)
        if self.walls and self.step_count == 0:
            self._open_books()

    def set_populations(self, f_global, streamed=False):
        """Load *global* shifted populations ``(Q, nz, ny, nx)`` (ghosts filled too);
        ``streamed``: where an in-place run stood in its pair of steps (checkpoints)."""
        ix, iy = self._local_index(0), self._local_index(1)
        local = np.asarray(f_global)[:, :, iy][:, :, :, ix]
        if self.scheme == "aa":
            self._inplace.assign(local, streamed=streamed)
        else:
            self._f[...] = local

    def _populations(self):
        """Local ``(Q, nz, lny, lnx)`` post-collision populations (a copy in place)."""
        return self._inplace.array() if self.scheme == "aa" else self._f

    def set_body_force(self, force_density_si):
        """Uniform body force per unit volume, N/m^3, shape (3,)."""
        self._body_force = body_force_to_lu(self.units, force_density_si)

    def set_particles(self, positions, velocities, omegas, radii):
        """All particles (SI (N,3), (N,3), (N,3), (N,), the same on every rank); maps the images
        that reach this rank's block and ghosts."""
        t0 = time.perf_counter()
        # the same conversion as FluidSolver.set_particles, so the centres are identical
        self._set_particle_arrays(*particles_to_lu(self.units, self.origin, positions,
                                                   velocities, omegas, radii, self.shape,
                                                   self.walls))
        self.time_split["mapping"] += time.perf_counter() - t0

    def _set_particle_arrays(self, centres, vels, omegas, radii):
        """As :meth:`lbm.solver.FluidSolver._set_particle_arrays`, for the images of the
        particles that reach this rank's block and ghosts (``_src``: the given index of each,
        in row order; ``_image_add``: the period added along x and y). A kept mapping keeps
        its images, and their local centres take the same arithmetic as a new mapping's."""
        n = len(centres)
        self.n_particles = n
        self._particles_lu = tuple(np.array(a, dtype=np.float64)
                                   for a in (centres, vels, omegas, radii))
        given, radii_given = self._particles_lu[0].reshape(n, 3), self._particles_lu[3]
        keep = self.mapping.keeps(given, radii_given)
        if not keep:
            self._src, self._image_add = self._images(given, radii_given)
        self._centres = np.ascontiguousarray((given[self._src] + self._image_add)
                                             - self._local_origin())
        self._vels = np.ascontiguousarray(self._particles_lu[1].reshape(n, 3)[self._src])
        self._omegas = np.ascontiguousarray(self._particles_lu[2].reshape(n, 3)[self._src])
        self._radii = np.ascontiguousarray(radii_given.reshape(n)[self._src])
        self._acc = np.zeros((min(self.shape[2], FORCE_CHUNKS), len(self._src), 6))
        self._particle_force = np.zeros((n, 6))
        self._partial_force = self._particle_force
        self._forces_reduced = True
        if not keep:
            map_spheres(self._centres, self._radii, self._period > 0, self._eps, self._ids)
            self.mapping.mapped(given, radii_given)

    def _images(self, centres, radii):
        """``(src, add)``: the given index of every image of a particle that reaches this
        rank's block and ghosts, and the period added to its centre along x and y (periodic
        images along a periodic axis only: the serial solver has platens on the others), in
        :func:`lbm.solids.row_order` of the local centres."""
        n = len(centres)
        src = np.arange(n)
        add = np.zeros((n, 3))
        reach = radii + _HALF_DIAG
        for axis in (0, 1):
            if not self.ghost[axis]:
                continue
            length = self.shape[axis]
            lo = self.offset[axis] - 1                     # first local cell (a ghost)
            hi = self.offset[axis] + self.owned[axis]      # last local cell (a ghost)
            keep_src, keep_add = [], []
            for k in ((0,) if "xy"[axis] in self.walls else (-1, 0, 1)):
                c = centres[src, axis] + k * length
                hit = (c + reach[src] > lo) & (c - reach[src] < hi)
                a = add[hit]
                a[:, axis] = k * length
                keep_src.append(src[hit])
                keep_add.append(a)
            src = np.concatenate(keep_src)
            add = np.concatenate(keep_add)
        order = row_order((centres[src] + add) - self._local_origin())  # as FluidSolver's
        return np.ascontiguousarray(src[order]), add[order]

    def _local_origin(self):
        """(3,) global index of local cell 0 along x, y (the first ghost), and z (0)."""
        return np.array([self.offset[a] - 1 if self.ghost[a] else 0 for a in (0, 1)] + [0])

    # ---- time stepping ---------------------------------------------------------------------
    def step(self, n=1):
        """Advance ``n`` steps (collective). Small blocks run on one numba thread, as in
        :meth:`lbm.solver.FluidSolver.step`."""
        lnx, lny, nz = self.local_shape
        with threads_for(lnx * lny * nz):
            self._step(n)

    def _step(self, n):
        ts = self.time_split
        for _ in range(n):
            planned = self._plan_platen_step() if self.walls else None
            cells = self.fluid_cells()   # those of this step, before a platen covers some
            # in place: an odd step between the two exchanges of the module notes, an even
            # one without any
            odd = self.scheme == "aa" and not self._inplace.streamed
            if self.scheme == "pull":
                self.exchange(self._f)
            elif odd:
                self.exchange(self._inplace.view(), mode="aa_forward")
            t0 = time.perf_counter()
            if self.scheme == "pull":
                collide_stream(self, self.n_particles > 0, self._bulk_box(),
                               self._rect - self._shift)
            else:
                collide_stream_in_place(self, self._bulk_box(), self._rect - self._shift)
            ts["kernel"] += time.perf_counter() - t0
            if odd:
                self.exchange(self._inplace.view(), mode="aa_reverse")
            t1 = time.perf_counter()
            if self.n_particles or self.walls:
                self._fold_forces()
            if self.walls:
                self._book_wall_step(self._wacc.sum(axis=0), planned)
            t2 = time.perf_counter()
            ts["forces"] += t2 - t1
            self.step_count += 1
            if self.check_every > 0 and self.step_count % self.check_every == 0:
                self._check(cells)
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
        """(N, 6) particle force/torque of the last step, summed over ranks with this rank's
        share of the platen forces in the same ``Allreduce`` (collective)."""
        if not self._forces_reduced:
            from mpi4py import MPI
            t0 = time.perf_counter()
            buf = np.concatenate([self._partial_force.ravel(), self._platen_force.ravel()])
            self.comm.Allreduce(MPI.IN_PLACE, buf, op=MPI.SUM)
            self._particle_force = buf[:-20].reshape(-1, 6)
            self._platen_force_total = buf[-20:].reshape(4, 5)
            self._forces_reduced = True
            self.time_split["forces"] += time.perf_counter() - t0
        return self._particle_force

    def _bulk_box(self):
        """``x0, x1, y0, y1`` (local) of the cells the bulk kernel answers for (forces,
        unstable cells, and all the in-place bulk kernel updates): the owned cells inside the
        fluid rectangle's interior (the perimeter is the wall pass's, as in
        :meth:`lbm.solver.FluidSolver._bulk_box`); never a ghost cell."""
        nx, ny, _ = self.shape
        i0, i1, j0, j1 = self._rect
        box = np.array([i0 + 1, i1, j0 + 1, j1]) if self.walls else np.array([0, nx, 0, ny])
        if "x" not in self.walls:
            box[:2] = (0, nx)
        local = box - self._shift
        lo = np.maximum(local[0::2], self._window[0::2])
        hi = np.maximum(np.minimum(local[1::2], self._window[1::2]), lo)
        return np.array([lo[0], hi[0], lo[1], hi[1]], dtype=np.int64)

    # ---- hooks of lbm.platen_motion.PlatenMotion -------------------------------------------
    def _mean_density_lu(self):
        from mpi4py import MPI
        rho = self._owned_moments()[0]
        return self.comm.allreduce(float(rho.sum()), op=MPI.SUM) / float(np.prod(self.shape))

    def _exchange_ghosts(self, f):
        self.exchange(f, full=True)

    def _sum_over_ranks(self, a):
        from mpi4py import MPI
        total = np.empty_like(a)
        self.comm.Allreduce(a, total, op=MPI.SUM)
        return total

    def _check(self, cells):
        """Global instability check of the last step, whose owned fluid cells were ``cells``
        (:meth:`fluid_cells` before the step); every rank raises if any rank counted unstable
        cells. A rank that counted some names the cause and one of those cells (global
        indices) and gives the count over all ranks; the others say another rank did."""
        total = float(self._sum_over_ranks(np.array([self._stats.sum()]))[0])
        if total == 0.0:
            return
        if self._stats.sum() > 0.0:
            check_stats(self._stats, self.step_count, self.mach_limit, self._populations,
                        cells, (0, self._shift[2], self._shift[0]), total)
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

    def platen_forces_si(self):
        """(4, 3) N: fluid force on each platen, last step (collective; see
        :meth:`lbm.solver.FluidSolver.platen_forces_si`)."""
        return self.units.force_to_si(self._platen_books()[:, :3].copy())

    def _platen_books(self):
        """(4, 5) platen force and pore-pressure sums of the last step, summed over ranks
        (collective)."""
        self._reduced_forces()
        return self._platen_force_total

    def _owned_moments(self):
        rho, u = moments(self._populations(), self._body_force)
        s = self.owned_slice
        return rho[s], u[s]

    def fluid_cells(self):
        """Local index ``(slice_z, slice_y, slice_x)`` of this rank's owned cells between the
        platens (all owned cells without platens; possibly empty)."""
        lo = np.maximum(self._rect[0::2] - self._shift[0::2], self._window[0::2])
        hi = np.maximum(np.minimum(self._rect[1::2] + 1 - self._shift[0::2],
                                   self._window[1::2]), lo)
        return (slice(None), slice(lo[1], hi[1]), slice(lo[0], hi[0]))

    def _allreduce(self, values):
        """Sum of ``values`` (sequence of floats) over the ranks, as an array."""
        from mpi4py import MPI
        out = np.array(values, dtype=np.float64)
        self.comm.Allreduce(MPI.IN_PLACE, out, op=MPI.SUM)
        return out

    def fluid_mass_lu(self):
        """Lattice mass between the platens (of the whole lattice without platens) minus the
        strip books, as :meth:`lbm.solver.FluidSolver.fluid_mass_lu` (collective)."""
        rho = moments(self._populations(), self._body_force)[0][self.fluid_cells()]
        return float(self._allreduce([rho.sum() - self._strip.sum()])[0])

    def fluid_momentum_lu(self):
        """(3,) lattice momentum of the fluid cells between the platens (collective)."""
        rho, u = moments(self._populations(), self._body_force)
        s = self.fluid_cells()
        return self._allreduce((rho[s][..., None] * u[s]).sum(axis=(0, 1, 2)))

    def mean_pressure_si(self, inside_particles=False):
        """Mean pore pressure between the platens, Pa, weighted by the fluid fraction (or,
        ``inside_particles``, by the covering fraction) as in
        :meth:`lbm.solver.FluidSolver.mean_pressure_si` (collective)."""
        s = self.fluid_cells()
        rho = moments(self._populations(), self._body_force)[0][s]
        eps = self._eps[(slice(None),) + s].astype(np.float64).sum(axis=0)
        weight = eps if inside_particles else 1.0 - eps
        num, den = self._allreduce([((rho - 1.0) * weight).sum(), weight.sum()])
        return float(self.units.pressure_to_si(CS2 * num / den) if den > 0.0 else 0.0)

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
        return self.gather(self._populations(), root)

    def gather_density_lu(self, root=0):
        """Global ``(nz, ny, nx)`` density on ``root``."""
        return self.gather(moments(self._populations(), self._body_force)[0], root)

    def gather_velocity_si(self, root=0):
        """Global ``(nz, ny, nx, 3)`` velocity (m/s) on ``root``."""
        u = moments(self._populations(), self._body_force)[1]
        g = self.gather(np.moveaxis(u, -1, 0), root)
        return None if g is None else self.units.velocity_to_si(np.moveaxis(g, 0, -1))

    def density_lu(self, root=0):
        """Global ``(nz, ny, nx)`` lattice density on ``root``, None elsewhere (collective)."""
        return self.gather_density_lu(root)

    def velocity_si(self, root=0):
        """Global ``(nz, ny, nx, 3)`` velocity (m/s) on ``root``, None elsewhere."""
        return self.gather_velocity_si(root)

    def pressure_si(self, root=0):
        """Global ``(nz, ny, nx)`` pressure relative to the reference (Pa) on ``root``."""
        rho = self.gather_density_lu(root)
        return None if rho is None else self.units.density_lu_to_pressure_si(rho)

    def solid_fraction(self, root=0):
        """Global ``(nz, ny, nx)`` particle covering fraction on ``root``, None elsewhere."""
        return self.gather(self._eps.astype(np.float64).sum(axis=0), root)

    # ---- checkpoint -----------------------------------------------------------------------
    def state(self, root=0):
        """Checkpoint of the whole lattice on ``root`` (None elsewhere; collective), in the
        format of :meth:`lbm.solver.FluidSolver.state`: global arrays and books, so it
        restarts on any number of ranks, or serially."""
        forces = self._reduced_forces()
        strip = self._allreduce(self._strip)
        f, eps, ids = (self.gather(a, root) for a in (
            self._populations(), self._eps, numbered_as_given(self._ids, self._src)))
        if self.rank != root:
            return None
        centres, vels, omegas, radii = self._particles_lu
        d = {"f": f, "eps": eps, "ids": ids, "centres": centres,
             "mapped_centres": self.mapping.mapped_centres(centres),
             "mappings": np.array(self.mapping.mappings), "vels": vels,
             "omegas": omegas, "radii": radii, "rect": self._rect, "strip": strip,
             "platen_lu": self._platen_lu, "platen_v_lu": self._platen_v_lu,
             "body_force": self._body_force, "particle_force": forces,
             "platen_force": self._platen_force_total,
             "f_streamed": self.scheme == "aa" and self._inplace.streamed}
        d = {k: np.array(v, copy=True) for k, v in d.items()}
        d["step_count"] = np.array(self.step_count)
        return d

    def load_state(self, d):
        """Restore a :meth:`state` dict (or a :class:`lbm.solver.FluidSolver` one) of the same
        global shape and precision, on every rank (collective)."""
        nx, ny, nz = self.shape
        if d["f"].shape != (Q, nz, ny, nx) or d["f"].dtype != self._dtype:
            raise ValueError(f"state populations {d['f'].shape} {d['f'].dtype} do not match "
                             f"this lattice {(Q, nz, ny, nx)} {self._dtype}")
        self.set_populations(d["f"], streamed=self.scheme == "aa"
                             and bool(d.get("f_streamed", False)))
        restore_particles(self, d)
        self._rect = np.array(d["rect"], dtype=np.int64)
        self._strip = np.array(d["strip"], float) if self._keeps_books else np.zeros(4)
        self._platen_lu = np.array(d["platen_lu"], float)
        self._platen_v_lu = np.array(d["platen_v_lu"], float)
        self._body_force = np.array(d["body_force"], float)
        self._partial_force = np.array(d["particle_force"], float)
        self._particle_force = self._partial_force
        self._platen_force = np.array(d["platen_force"], float)
        self._platen_force_total = self._platen_force
        self._forces_reduced = True
        if not self._keeps_books:
            self._platen_force = np.zeros((4, 5))
        self.step_count = int(d["step_count"])
