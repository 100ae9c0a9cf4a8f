"""Where the platens are, how fast they move, and the fluid mass they hold: one code path
for the serial lattice (:class:`lbm.solver.FluidSolver`) and the decomposed one
(:class:`lbm.parallel.ParallelFluid`).

The platen geometry is global and the same on every process: positions and velocities in
cell-index coordinates of the whole lattice (``_platen_lu``, ``_platen_v_lu``) and the
fluid rectangle ``_rect`` (global inclusive indices, :func:`lbm.walls.fluid_rectangle`).
What is per process is the share of the lattice a process updates: the host class says
which cells through the hooks below, and keeps its share of the books:

* ``_strip`` (4,): this process' share of the strip books of :mod:`lbm.walls` (the whole
  books on one process; on a decomposed lattice rank 0 also holds the initial strips and
  the global books are the sum over ranks);
* ``_platen_force`` (4, 5): this process' share of the fluid force on each platen (x, y,
  z) and of the two sums of its pore pressure (:meth:`PlatenMotion.platen_pore_pressures_si`).

Hooks of the host: ``_mean_density_lu()`` (the whole lattice's mean density),
``_exchange_ghosts(f)`` (refresh whole ghost cells before cells are covered or refilled),
``_sum_over_ranks(a)`` (an array summed over the processes), ``_cell_shift`` ((x, y): global
minus local cell index) and the attribute ``_keeps_books`` (this process holds the initial
strip books). The mixin also reads the host's ``_window`` (its owned cells, local indices),
``_eps`` (the particle map), ``scheme`` and the populations ``_f`` or ``_inplace``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lbm.diagnostics import speed_limit_u2
from lbm.walls import (
    boundary_pore_terms,
    fluid_rectangle,
    move_rectangle,
    pore_reference,
    strip_offsets,
)

#: fewest cells along an axis with platens: one behind each platen, two of fluid
MIN_WALLED_CELLS = 4


def check_platen_speed(velocity_lu, mach_limit):
    """ValueError if a platen moves (normal or sliding, lattice units) faster than the
    instability check lets the fluid move (``mach_limit``, :func:`speed_limit_u2`): the
    fluid next to it would fail the check, and the moving-wall term (Ladd) holds for
    slow walls only (at 1.3 cells per step, allowed by a raised limit, the platens swept
    fluid into the mass books without compressing the rest)."""
    fastest = float(np.sqrt((np.asarray(velocity_lu) ** 2).sum(axis=-1)).max())
    limit = float(np.sqrt(speed_limit_u2(mach_limit)))
    if not fastest <= limit:
        raise ValueError(f"a platen moves at {fastest:.3g} cells per step, above the fluid's "
                         f"limit {limit:.3g} (mach_limit {mach_limit:g} times c_s); lower "
                         "its velocity or the time step")


@dataclass(frozen=True)
class PlatenState:
    """Positions and velocities of the four platens, SI.

    Attributes
    ----------
    position : (4,) float
        x-min, x-max (x coordinates, m), y-min, y-max (y coordinates, m) of the platens.
    velocity : (4,) float
        Normal velocity of each platen, m/s, signed along +x (x platens) or +y (y platens).
    sliding : (4, 3) float or None
        Optional in-plane (tangential) velocity of each platen, m/s; its normal component
        is ignored. Default: no sliding.
    """

    position: np.ndarray
    velocity: np.ndarray
    sliding: np.ndarray = field(default=None)

    def __post_init__(self):
        for name in ("position", "velocity"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.shape != (4,) or not np.isfinite(v).all():
                raise ValueError(f"PlatenState.{name} must be 4 finite numbers "
                                 f"(x-min, x-max, y-min, y-max), got {v!r}")
            object.__setattr__(self, name, v)
        s = np.zeros((4, 3)) if self.sliding is None else np.asarray(self.sliding, float)
        if s.shape != (4, 3) or not np.isfinite(s).all():
            raise ValueError("PlatenState.sliding must be (4, 3) finite velocities or None")
        object.__setattr__(self, "sliding", s)
        if self.position[0] >= self.position[1] or self.position[2] >= self.position[3]:
            raise ValueError(f"PlatenState.position {self.position} must satisfy "
                             "x-min < x-max and y-min < y-max")


class PlatenMotion:
    """Mixin of the lattice classes with platens (see the module docstring)."""

    def _init_platens(self):
        """No platens yet (the rectangle is the whole lattice); with walls, platens one cell
        inside the box faces, at rest."""
        nx, ny, _ = self.shape
        for axis, n in zip("xy", (nx, ny), strict=True):
            if axis in self.walls and n < MIN_WALLED_CELLS:
                raise ValueError(f"platens along {axis} need at least {MIN_WALLED_CELLS} "
                                 f"cells there (a cell behind each platen and two of fluid), "
                                 f"got {n}")
        self._rect = np.array([0, nx - 1, 0, ny - 1], dtype=np.int64)
        self._strip = np.zeros(4)
        self._platen_force = np.zeros((4, 5))
        self._platen_lu = np.array([-0.5, nx - 0.5, -0.5, ny - 0.5])
        self._platen_v_lu = np.zeros((4, 3))
        if self.walls:
            lo = self.origin[:2] + self.units.dx
            hi = self.origin[:2] + (np.array([nx, ny]) - 1) * self.units.dx
            self.set_platens(PlatenState(position=[lo[0], hi[0], lo[1], hi[1]],
                                         velocity=np.zeros(4)))

    def set_platens(self, platens):
        """Place the platens (SI :class:`PlatenState`); cells they sweep are
        covered/refilled.

        Before the first step this initialises the platens: the strip books are set to the
        fluid the lattice holds (or lacks) between its faces and the platens. Later calls
        move the platens: cells they sweep are covered or refilled (mass kept in the
        books). Between calls the platens advance by ``velocity * dt`` every step; the
        fluid feels the platens' motion through their velocity (moving-wall term), so keep
        positions and velocities consistent.
        """
        if not self.walls:
            raise ValueError("set_platens needs walls=True or 'y'; this solver is periodic")
        u = self.units
        pos_lu = np.empty(4)
        pos_lu[:2] = u.length_to_lu(platens.position[:2] - self.origin[0]) - 0.5
        pos_lu[2:] = u.length_to_lu(platens.position[2:] - self.origin[1]) - 0.5
        v_lu = u.velocity_to_lu(platens.sliding.copy())
        v_lu[:2, 0] = u.velocity_to_lu(platens.velocity[:2])
        v_lu[2:, 1] = u.velocity_to_lu(platens.velocity[2:])
        if "x" not in self.walls:
            pos_lu[:2] = (-0.5, self.shape[0] - 0.5)
            v_lu[:2] = 0.0
        check_platen_speed(v_lu, self.mach_limit)
        new_rect = fluid_rectangle(pos_lu, self.shape, xwall="x" in self.walls)
        if self.step_count == 0:
            self._rect = new_rect
        else:
            self._move_rectangle(new_rect, v_lu)
        self._platen_lu = pos_lu
        self._platen_v_lu = v_lu
        if self.step_count == 0:
            self._open_books()

    def _open_books(self):
        """Before the first step (after :meth:`set_platens` or a new initial state): the strip
        books are the fluid the lattice holds (or lacks) between its faces and the platens at
        its mean density, ``rho (V_lattice - V_platens)``. The x strips span the lattice's y
        length, the y strips the platens' x length, so that the corners count once."""
        i0, i1, j0, j1 = self._rect
        p = self._platen_lu
        x_length = p[1] - p[0] if "x" in self.walls else i1 - i0 + 1
        area = np.array([j1 - j0 + 1, j1 - j0 + 1, x_length, x_length])
        s = strip_offsets(p, self._rect) * area * self.shape[2]
        if "x" not in self.walls:
            s[:2] = 0.0
        rho_mean = self._mean_density_lu()   # collective on a decomposed lattice
        self._strip = s * rho_mean if self._keeps_books else np.zeros(4)

    def _move_rectangle(self, new_rect, v_lu):
        """Cover / uncover cells so that the fluid rectangle becomes ``new_rect``
        (:func:`lbm.walls.move_rectangle`): the x platens first, then the y platens over the
        updated x range, each pass after a refresh of the ghost layers (a refilled cell
        next to a block face reads its neighbour there) and with the pore density next to
        each platen at that moment (:func:`lbm.walls.pore_reference`, summed in global
        order, so that a decomposed lattice refills the cells as one process does, bit for
        bit). Not the pore-pressure books of the wall pass (``_platen_force``): those are of
        the step before the x pass, and each rank sums its share in its own order. Rare (a
        platen crossing a node), so the in-place scheme goes through the pull layout, an
        exact round trip. Collective on a decomposed lattice."""
        if np.array_equal(new_rect, self._rect):
            return
        f = self._f if self.scheme == "pull" else self._inplace.array()
        shift = np.repeat(self._cell_shift, 2)
        x_first = self._rect.copy()
        x_first[:2] = new_rect[:2]
        for target in (x_first, np.asarray(new_rect, dtype=np.int64)):
            if np.array_equal(target, self._rect):
                continue
            self._exchange_ghosts(f)
            local = self._rect - shift
            terms = np.zeros((4, 2, self.shape[2], max(self.shape[:2])))
            boundary_pore_terms(f, self._eps, local, self._window, self._cell_shift,
                                "x" in self.walls, terms)
            reference = pore_reference(self._sum_over_ranks(terms))
            move_rectangle(f, local, target - shift, v_lu, self._strip, self._window,
                           self._eps, reference)
            self._rect = target.copy()
        if self.scheme == "aa":
            self._inplace.assign(f, streamed=self._inplace.streamed)

    def _wall_velocity(self):
        """Platen velocities for the moving-wall term, (4, 3) lattice units.

        The lattice fluid column between two platens has the lattice length
        ``L_lat = i1 - i0 + 1`` (halfway bounce-back at the lattice faces), the physical
        one ``L = x_max - x_min``. For the lattice density to follow the physical volume
        (``rho V = const``), the column must be compressed at the physical strain rate, so
        the normal velocity in the moving-wall term is scaled by ``L_lat / L`` (a factor
        ``1 + O(1/L)``; the platen positions advance with the true velocity).
        """
        v = self._platen_v_lu.copy()
        i0, i1, j0, j1 = self._rect
        p = self._platen_lu
        if "x" in self.walls:
            v[:2, 0] *= (i1 - i0 + 1) / (p[1] - p[0])
        v[2:, 1] *= (j1 - j0 + 1) / (p[3] - p[2])
        return v

    def _area_ratio(self):
        """(4,) physical / lattice area of each platen (the transverse lengths' ratio)."""
        i0, i1, j0, j1 = self._rect
        p = self._platen_lu
        rx = (p[1] - p[0]) / (i1 - i0 + 1) if "x" in self.walls else 1.0
        ry = (p[3] - p[2]) / (j1 - j0 + 1)
        return np.array([ry, ry, rx, rx])

    def _plan_platen_step(self):
        """``(positions, rectangle)``: where the platens will be after the coming step (one
        step of their velocity) and the fluid rectangle there. Called before the step, so
        that platens which would leave no fluid between them stop the run with the lattice
        as it was (:func:`lbm.walls.fluid_rectangle`)."""
        v = self._platen_v_lu
        positions = self._platen_lu + np.array([v[0, 0], v[1, 0], v[2, 1], v[3, 1]])
        return positions, fluid_rectangle(positions, self.shape, xwall="x" in self.walls)

    def _book_wall_step(self, w, planned):
        """After a step: book this process' wall sums ``w`` (4, 6: injected mass, force x,
        y, z, pore-pressure sums per platen), then move the platens to ``planned``
        (:meth:`_plan_platen_step`, made before the step)."""
        self._strip += w[:, 0]
        self._platen_force = np.concatenate([w[:, 1:4] * self._area_ratio()[:, None],
                                             w[:, 4:6]], axis=1)
        positions, new_rect = planned
        self._platen_lu = positions
        if not np.array_equal(new_rect, self._rect):
            self._move_rectangle(new_rect, self._platen_v_lu)

    def platen_pore_pressures_si(self):
        """(4,) Pa: pore pressure on each platen (x-min, x-max, y-min, y-max), last step,
        relative to the reference: the mean pressure of the cells next to the platen, each
        weighted by its fluid fraction ``1 - eps`` (collective on a decomposed lattice).

        This, not the momentum exchange of :meth:`platen_forces_si`, is the fluid's normal
        stress on a platen in a packing: the lattice fluid inside particles that touch the
        platen is not pore fluid (the PSM keeps it on the lattice but drives it at the solid
        velocity), and it drifts away from the pore pressure (measured before the moving-wall
        term was split, :func:`lbm.walls.wall_normal_velocities`: -100 Pa next to the lateral
        and +360 Pa next to the axial platens at 72 Pa of pore pressure; with the split,
        within 12 Pa of the pores next to a side platen at I = 1e-2; at I = 1e-3 it lags a
        rising pore pressure, as the fluid inside every particle does, docs/status.md); the
        momentum exchange passes that pressure to the platen. A platen covered by particles
        along its whole length has no pore pressure: NaN.
        """
        sums = self._platen_books()[:, 3:5]
        with np.errstate(invalid="ignore", divide="ignore"):
            rho = 1.0 + sums[:, 0] / sums[:, 1]
        return self.units.density_lu_to_pressure_si(rho)

    def fluid_edges(self):
        """(4,) int: global cell index of the fluid cells next to the x-min, x-max, y-min and
        y-max platens (the fluid rectangle); an entry changes when that platen crosses a
        cell centre (docs/status.md: the crossings of the side platens disturb the pore
        pressure next to them)."""
        return self._rect.copy()

    def platen_positions_si(self):
        """(4,) m: current platen positions (x-min, x-max, y-min, y-max)."""
        u = self.units
        p = u.length_to_si(self._platen_lu + 0.5)
        return p + np.repeat(self.origin[:2], 2)

    def pore_volume_si(self):
        """Volume between the platens, m^3 (box volume if periodic)."""
        p = self.platen_positions_si()
        nx, ny, nz = self.shape
        dx = self.units.dx
        lx = p[1] - p[0] if "x" in self.walls else nx * dx
        ly = p[3] - p[2] if "y" in self.walls else ny * dx
        return lx * ly * nz * dx
