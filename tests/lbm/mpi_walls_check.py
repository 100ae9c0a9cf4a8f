"""Decomposed lattice with moving platens == serial: ``mpirun -np R python mpi_walls_check.py``.

One case per decomposition (``--dims``, default y only): a 30 x 36 x 6 lattice, four platens
moving at lattice speeds of 0.004-0.01 (the x-min and y-max platens outwards, the others
inwards, with sliding components), so that every platen crosses 1-4 cell centres in 200
steps, on rank boundaries too; the platens are re-placed every 10 steps at slightly
different positions and speeds, as the coupler does; five moving, spinning PSM spheres
straddling the block faces, touching platens and a corner of the fluid rectangle. Rank 0
runs :class:`lbm.solver.FluidSolver` alongside and compares:

* populations of every cell: bit-identical with y-only decompositions; with x decomposed too,
  within 1e-13 of the largest population (the 1-ulp row-path effect of
  ``mpi_lattice_check.py``);
* fluid mass between the platens (strip books summed over ranks) and mean pore pressure:
  relative 1e-13; platen forces and particle forces/torques: 1e-12 of the largest
  (summation order only);
* the instability check's count of unstable cells in one more step with the Mach limit at
  the fluid's median speed (per z plane, summed over the ranks,
  :func:`mpi_lattice_check.unstable_counts`): the serial solver's (each rank counts its
  owned fluid cells, no ghost cell; to 2 cells with x cut, where the populations differ by
  round-off);
* restart: the parallel state at step 100 (:meth:`ParallelFluid.state`, a global
  checkpoint), loaded into a new decomposed lattice, continues to the same step-200
  populations bit for bit; the serial state loaded into a decomposed lattice, and the
  parallel state loaded into a serial solver, too (within the population bound above);
  the two checkpoints hold the same particle map (``eps``, and ``ids`` numbering the
  particles as given).

``--scheme aa`` runs both solvers in place (y blocks only; with ``--steps`` odd at half
time, e.g. 202, the checkpoint falls after an odd step); ``--precision fp32`` stores both in
float32 (the coupled runs' ``[fluid] precision``), under the same checks.
``--remap-distance D`` (cells) moves the spheres with their velocities at every step and
keeps a mapping until one has moved D (:class:`lbm.solids.MappingReuse`, the coupled runs'
``[coupling] remap_distance``): the ranks and the serial solver map at the same steps.

Rank 0 prints one JSON line ``{"ok": ..., "cases": [...]}``; every rank exits 1 on failure.
"""

import argparse
import json
import sys

import numpy as np
from mpi4py import MPI
from mpi_lattice_check import unstable_counts

from lbm.parallel import ParallelFluid
from lbm.solver import FluidSolver, PlatenState
from lbm.units import UnitConverter

DX = 2.0**-20
UNITS = UnitConverter.from_tau(dx=DX, nu=1.0e-6, rho=1000.0, tau=0.8)
SHAPE = (30, 36, 6)
#: platen positions (cells: x-min, x-max, y-min, y-max, as centre coordinates) and speeds
PLATENS_LU = np.array([3.3, 26.6, 2.7, 32.2])
SPEEDS_LU = np.array([-0.004, -0.008, 0.01, 0.006])
SLIDING_LU = np.array([[0.0, 0.002, 0.001], [0.0, -0.001, 0.0],
                       [0.003, 0.0, -0.001], [-0.002, 0.0, 0.0]])
SPHERES = np.array([                # x, y, z, radius (cells)
    [10.25, 17.75, 3.5, 4.0],       # straddles y = 18 (2 ranks)
    [6.5, 5.5, 2.0, 2.5],           # next to the x-min / y-min corner
    [15.0, 29.0, 1.0, 3.0],         # straddles x = 15 (2 x 2) and y = 27 (4 ranks)
    [22.5, 9.25, 4.5, 3.5],         # straddles y = 9 (4 ranks)
    [24.0, 20.0, 5.0, 2.0],         # near the x-max platen
])


def platen_state(k, moved):
    """The platens handed to the lattice at step ``k`` (SI)."""
    wobble = 0.05 * np.sin(0.3 * k + np.arange(4)) if moved else 0.0
    pos = PLATENS_LU + (SPEEDS_LU * k if moved else 0.0) + wobble
    speed = SPEEDS_LU * (1.0 + 0.2 * np.sin(0.1 * k))
    return PlatenState(position=(pos + 0.5) * DX, velocity=UNITS.velocity_to_si(speed),
                       sliding=UNITS.velocity_to_si(SLIDING_LU))


def particles(k=0):
    """The spheres at step ``k``: moved by ``k`` steps of their mean velocity, with
    velocities and angular velocities that change from step to step."""
    rng = np.random.default_rng(11)
    n = len(SPHERES)
    v_lu = 4e-3 * rng.standard_normal((n, 3))
    omega_lu = 1e-3 * rng.standard_normal((n, 3))
    swing = 1.0 + 0.3 * np.sin(0.2 * k + np.arange(n))[:, None]
    return ((SPHERES[:, :3] + v_lu * k + 0.5) * DX, UNITS.velocity_to_si(v_lu * swing),
            UNITS.angular_velocity_to_si(omega_lu * swing), SPHERES[:, 3] * DX)


def initial_density():
    rng = np.random.default_rng(5)
    nx, ny, nz = SHAPE
    return 1.0 + 2e-3 * rng.standard_normal((nz, ny, nx))


def start(solver):
    """Initial state, the same for the serial and the decomposed lattice."""
    solver.set_equilibrium(initial_density(), np.zeros(3))
    solver.set_platens(platen_state(0, moved=False))
    solver.set_particles(*particles())


def advance(solver, k0, k1):
    """Steps ``k0 .. k1 - 1``: re-place the platens every 10 steps, as the coupler does; with a
    remap distance, move the spheres at every step."""
    for k in range(k0, k1):
        if k and k % 10 == 0:
            solver.set_platens(platen_state(k, moved=True))
        if solver.mapping.distance > 0.0:
            solver.set_particles(*particles(k))
        solver.step(1)


def readings(solver):
    """Collective readings: (mass, pressure, platen forces, platen pore pressures, particle
    forces, pressure of the fluid inside the particles) of the last step."""
    return (solver.fluid_mass_lu(), solver.mean_pressure_si(), solver.platen_forces_si(),
            solver.platen_pore_pressures_si(), solver.particle_forces_lu(),
            solver.mean_pressure_si(inside_particles=True))


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(b).max())


def run_case(comm, dims, steps, scheme, precision, remap):
    rank = comm.Get_rank()
    options = {"scheme": scheme, "precision": precision, "remap_distance_lu": remap}
    par = ParallelFluid(SHAPE, UNITS, comm=comm, dims=dims, walls=True, check_every=20,
                        **options)
    start(par)
    advance(par, 0, steps // 2)
    ckpt = par.state()
    advance(par, steps // 2, steps)
    mass, pressure, pforce, ppore, fforce, pin = readings(par)
    f_par = par.gather_populations()
    rect = par._rect.copy()

    # restart from the decomposed checkpoint on a fresh decomposed lattice
    again = ParallelFluid(SHAPE, UNITS, comm=comm, dims=dims, walls=True, check_every=20,
                          **options)
    again.load_state(comm.bcast(ckpt, root=0))
    advance(again, steps // 2, steps)
    f_again = again.gather_populations()
    mass_again = again.fluid_mass_lu()

    ser_state = None
    ser = None
    out = None
    if rank == 0:
        ser = FluidSolver(SHAPE, UNITS, walls=True, **options)
        f_ser = None
        start(ser)
        advance(ser, 0, steps // 2)
        ser_state = ser.state()
        advance(ser, steps // 2, steps)
        s_mass, s_pressure, s_pforce, s_ppore = ser.fluid_mass_lu(), ser.mean_pressure_si(), \
            ser.platen_forces_si(), ser.platen_pore_pressures_si()
        s_fforce = ser._particle_force
        s_pin = ser.mean_pressure_si(inside_particles=True)
        f_ser = ser.state()["f"]
        # the decomposed checkpoint continued serially
        ser_again = FluidSolver(SHAPE, UNITS, walls=True, **options)
        ser_again.load_state(ckpt)
        advance(ser_again, steps // 2, steps)
        f_ser_again = ser_again.state()["f"]
        diff = np.abs(f_par - f_ser)
        scale = np.abs(f_ser).max()
        out = {"dims": list(par.dims), "ranks": comm.Get_size(), "steps": steps,
               "scheme": scheme, "precision": precision, "remap_distance": remap,
               "mappings": par.mapping.mappings, "mappings_serial": ser.mapping.mappings,
               "checkpoint_between_mappings": not np.array_equal(ckpt["mapped_centres"],
                                                                 ckpt["centres"]),
               "rect_final": rect.tolist(), "rect_serial": ser._rect.tolist(),
               "rect_start": [int(v) for v in np.array(
                   [np.floor(PLATENS_LU[0]) + 1, np.ceil(PLATENS_LU[1]) - 1,
                    np.floor(PLATENS_LU[2]) + 1, np.ceil(PLATENS_LU[3]) - 1])],
               "populations_bitwise_equal": bool(np.array_equal(f_par, f_ser)),
               "populations_max_abs_diff": float(diff.max()),
               "populations_max_abs": float(scale),
               "mass_rel_diff": abs(mass - s_mass) / s_mass,
               "pressure_rel_diff": abs(pressure - s_pressure) / abs(s_pressure),
               "particle_pressure_rel_diff": abs(pin - s_pin) / abs(s_pin),
               "platen_force_rel_diff": rel(pforce, s_pforce),
               "platen_pore_pressure_rel_diff": rel(ppore, s_ppore),
               "particle_force_rel_diff": rel(fforce[:, :3], s_fforce[:, :3]),
               "particle_torque_rel_diff": rel(fforce[:, 3:], s_fforce[:, 3:]),
               "restart_bitwise_equal": bool(np.array_equal(f_again, f_par)),
               "checkpoint_maps_equal": bool(np.array_equal(ckpt["eps"], ser_state["eps"])
                                             and np.array_equal(ckpt["ids"], ser_state["ids"])),
               "parallel_to_serial_max_abs_diff": float(np.abs(f_ser_again - f_ser).max()),
               "restart_mass_rel_diff": abs(mass_again - mass) / mass}
    # the serial checkpoint continued on the decomposed lattice
    from_serial = ParallelFluid(SHAPE, UNITS, comm=comm, dims=dims, walls=True,
                                check_every=20, **options)
    from_serial.load_state(comm.bcast(ser_state, root=0))
    advance(from_serial, steps // 2, steps)
    f_from_serial = from_serial.gather_populations()
    counts, counts_ser = unstable_counts(comm, par, ser)      # one more step of each
    if rank == 0:
        out["unstable_cells"] = float(counts_ser.sum())
        out["unstable_count_diff"] = float(np.abs(counts - counts_ser).sum())
        x_cut = par.dims[0] > 1
        bound = 1e-13 * out["populations_max_abs"] if x_cut else 0.0
        out["serial_restart_max_abs_diff"] = float(np.abs(f_from_serial - f_ser).max())
        out["bound_populations_abs"] = bound
        out["ok"] = bool(out["populations_max_abs_diff"] <= bound
                         and out["serial_restart_max_abs_diff"] <= bound
                         and out["parallel_to_serial_max_abs_diff"] <= bound
                         and out["checkpoint_maps_equal"]
                         and out["restart_bitwise_equal"]
                         and out["rect_final"] == out["rect_serial"]
                         and out["rect_final"] != out["rect_start"]
                         and out["unstable_cells"] > 0.0
                         and out["unstable_count_diff"] <= (2.0 if x_cut else 0.0)
                         and out["mass_rel_diff"] < 1e-13
                         and out["restart_mass_rel_diff"] < 1e-13
                         and out["pressure_rel_diff"] < 1e-13
                         and out["particle_pressure_rel_diff"] < 1e-13
                         and max(out["platen_force_rel_diff"],
                                 out["platen_pore_pressure_rel_diff"],
                                 out["particle_force_rel_diff"],
                                 out["particle_torque_rel_diff"]) < 1e-12)
    return out


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--dims", default=None, help="comma list of PXxPY (default: y only)")
    p.add_argument("--scheme", default="pull", choices=("pull", "aa"),
                   help="lattice storage of both the decomposed and the serial solver")
    p.add_argument("--precision", default="fp64", choices=("fp64", "fp32"),
                   help="population type of both solvers")
    p.add_argument("--remap-distance", type=float, default=0.0,
                   help="cells; > 0: spheres move every step, mapped again after this far")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    all_dims = ([tuple(int(v) for v in d.split("x")) for d in args.dims.split(",")]
                if args.dims else [None])
    results = [run_case(comm, dims, args.steps, args.scheme, args.precision,
                        args.remap_distance)
               for dims in all_dims]
    ok = True
    if comm.Get_rank() == 0:
        ok = all(r["ok"] for r in results)
        print(json.dumps({"ok": ok, "cases": results}), flush=True)
    return 0 if comm.bcast(ok, root=0) else 1


if __name__ == "__main__":
    sys.exit(main())
