"""Our kernels, timed through the public API ``lbm.solver.FluidSolver``.

Physical set-up of every run (SI, converted by ``lbm.units.UnitConverter``): water-like fluid,
``nu = 1e-6 m^2/s``, ``rho = 1000 kg/m^3``, ``dx = 0.123 um`` (the paper's lattice), ``tau = 0.8``,
periodic box (``walls=False``). The PSM runs add a periodic FCC bed of spheres filling 70 % of the
box (:func:`benchmarks.packing.fcc_bed`) with small random translational and angular velocities
(|u| ~ 1e-3 lattice units) so that the solid-velocity terms are not trivially zero.

MLUPS = cells * steps / seconds / 1e6, where seconds is either the wall time of ``solver.step``
or the ``'kernel'`` entry of ``solver.time_split`` (the stream-collide kernel alone).
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.packing import fcc_bed

DX_SI = 0.123e-6
NU_SI = 1.0e-6
RHO_SI = 1000.0
TAU = 0.8


def make_units():
    """The benchmark's :class:`lbm.units.UnitConverter` (paper dx, water, tau = 0.8)."""
    from lbm.units import UnitConverter

    return UnitConverter.from_tau(DX_SI, NU_SI, RHO_SI, TAU)


def make_solver(shape: tuple[int, int, int], precision: str, scheme: str = "aa"):
    """A periodic :class:`lbm.solver.FluidSolver` at rest on ``shape`` cells; ``scheme`` "aa"
    (in place, the solver's default) or "pull" (two grids)."""
    from lbm.solver import FluidSolver

    return FluidSolver(shape=tuple(int(n) for n in shape), units=make_units(),
                       origin=(0.0, 0.0, 0.0), precision=precision, walls=False, scheme=scheme)


def particle_arrays(centres_cells: np.ndarray, radii_cells: np.ndarray, seed: int = 1):
    """SI ``(positions, velocities, omegas, radii)`` for spheres given in cells.

    positions: (N, 3) m; velocities: (N, 3) m/s, |u| ~ 1e-3 lattice units; omegas: (N, 3) rad/s,
    surface speed ~ 1e-3 lattice units; radii: (N,) m.
    """
    units = make_units()
    rng = np.random.default_rng(seed)
    n = len(centres_cells)
    radii_cells = np.broadcast_to(np.asarray(radii_cells, dtype=np.float64), (n,))
    u_lu = 1e-3 * rng.standard_normal((n, 3))
    w_lu = 1e-3 * rng.standard_normal((n, 3)) / radii_cells[:, None]
    return (np.ascontiguousarray(centres_cells * DX_SI),
            u_lu * DX_SI / units.dt,
            w_lu / units.dt,
            np.ascontiguousarray(radii_cells * DX_SI))


def add_bed(solver, shape: tuple[int, int, int], fraction: float = 0.70) -> dict:
    """Map the FCC bed onto ``solver``; returns the bed description (counts, radius, mapping s)."""
    centres, radius = fcc_bed(shape, fraction=fraction)
    args = particle_arrays(centres, np.full(len(centres), radius))
    t0 = time.perf_counter()
    solver.set_particles(*args)
    return {"spheres": int(len(centres)), "radius_cells": radius, "volume_fraction": fraction,
            "set_particles_s": time.perf_counter() - t0}


def _split(solver) -> dict:
    """Copy of ``solver.time_split`` (seconds per phase), empty if the solver has none."""
    return dict(getattr(solver, "time_split", {}) or {})


def run_steps(solver, steps: int) -> tuple[float, dict]:
    """Advance ``solver`` by ``steps``; returns (wall seconds, seconds per step of each phase).

    The phases are the increments of ``solver.time_split`` ('kernel', 'mapping', 'forces').
    """
    before = _split(solver)
    t0 = time.perf_counter()
    solver.step(steps)
    wall = time.perf_counter() - t0
    after = _split(solver)
    return wall, {k: (after[k] - before.get(k, 0.0)) / steps for k in after}


def warm_up(solver) -> None:
    """Two untimed steps: the first compiles (or loads the cache) and writes one population grid,
    the second writes the other (``np.zeros`` pages are mapped on first write, so without this
    the first timed step pays ~1 GB of page faults)."""
    solver.step(2)


def summarise(cells: int, steps: int, wall: float, phases: dict) -> dict:
    """MLUPS of one timed repetition: from the 'kernel' phase when reported, else from wall."""
    kernel_s = phases.get("kernel", 0.0) * steps
    seconds = kernel_s if kernel_s > 0.0 else wall
    return {"mlups": cells * steps / seconds / 1e6, "mlups_wall": cells * steps / wall / 1e6,
            "seconds_per_step": {"wall": wall / steps, **phases}}


def time_steps(solver, cells: int, steps: int, repetitions: int) -> dict:
    """Best-of-``repetitions`` MLUPS of ``solver.step(steps)`` after :func:`warm_up`.

    Returns ``mlups`` (from the ``'kernel'`` time when the solver reports one, else wall),
    ``mlups_wall``, and the per-step seconds of each ``time_split`` phase in the best repetition.
    """
    warm_up(solver)
    best = None
    for _ in range(repetitions):
        wall, phases = run_steps(solver, steps)
        if best is None or wall < best[0]:
            best = (wall, phases)
    return {**summarise(cells, steps, *best), "steps": int(steps), "repetitions": int(repetitions)}
