"""Decomposed lattice == serial lattice: run under ``mpirun -np R python mpi_lattice_check.py``.

Every case runs the same lattice with :class:`lbm.parallel.ParallelFluid` on all ranks and with
:class:`lbm.solver.FluidSolver` on rank 0, then compares on rank 0 the gathered populations,
the global mass and momentum and the particle forces/torques. Rank 0 prints one JSON object
(``{"ok": ..., "cases": [...]}``) and every rank exits 1 if any bound is broken.

Cases (32 x 32 x 8 by default, 200 steps, perturbed Taylor-Green-like density and velocity
with all three velocity components non-zero):

* ``fluid``: BGK fp64, no particles. Bound: bit-identical populations.

Every case also compares the instability check's count of unstable cells in one more step
whose Mach limit is the median speed of the fluid (per z plane, summed over the ranks,
:func:`unstable_counts`): the same count (each rank counts its owned cells only, never a
ghost cell; where the populations differ by round-off a cell within it of the limit could
go either way: at most 2 cells), and that a further step with the check on raises on every
rank, the message giving the count over all ranks (:func:`raise_on_every_rank`).

Mass: relative difference < 1e-13; momentum: difference < 1e-11 of ``sum |rho u|`` (the
global sums are taken in a different order: naive summation error ~ N eps).
* ``psm``: BGK fp64 with five moving, spinning spheres (radius 3-4.5 cells) straddling the
  block faces, the periodic y and x boundaries, and one block corner; centres are exact
  binary fractions, so every shifted coordinate is exact. Bound: bit-identical populations;
  forces/torques within 1e-13 of the largest (summation order only).
  With x decomposed (``--dims 2x2``) the bound is 1e-13 of the largest population instead:
  see :func:`split_row_report` (measured ~3e-15, all in fluid cells of rows cut by an x face).
* ``psm_generic``: TRT fp32 storage, body force, the same spheres moved by irrational
  fractions of a cell. Bound: populations within 1e-12 (absolute, shifted populations are
  ~1e-2), forces within 1e-11 relative; the measured values are printed. With x
  decomposed, the x faces' 1-ulp row-path differences (:func:`split_row_report`) are float32
  ulps: populations, momentum within 16 float32 epsilons, forces and torques within 64,
  mass within 2e-10 (the fp32 mass budget of the coupled tests).
"""

import argparse
import contextlib
import json
import sys

import numpy as np
from mpi4py import MPI

from lbm.diagnostics import LatticeInstability
from lbm.lattice import CS2
from lbm.parallel import ParallelFluid
from lbm.solver import FluidSolver
from lbm.units import UnitConverter

DX = 2.0**-20          # a power of two: SI <-> lattice positions convert exactly
UNITS = UnitConverter.from_tau(dx=DX, nu=1.0e-6, rho=1000.0, tau=0.8)

# sphere centres in cell coordinates (x, y, z) and radii (cells), for a 32 x 32 x 8 lattice
SPHERES = np.array([
    [10.25, 15.75, 3.5, 4.0],    # straddles y = 16 (2 and 4 ranks)
    [24.5, 0.375, 5.25, 3.5],    # straddles the periodic y boundary
    [15.875, 24.125, 1.0, 4.5],  # straddles x = 16 and y = 24: a block corner for 2 x 2
    [0.625, 8.5, 6.75, 3.0],     # straddles the periodic x boundary and y = 8 (4 ranks)
    [5.0, 28.0, 4.0, 3.25],      # inside one block
])


def initial_fields(shape, seed=3):
    """Perturbed Taylor-Green density (lattice) and velocity (SI), global ``[z, y, x]``."""
    nx, ny, nz = shape
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    kx, ky, kz = 2 * np.pi * x / nx, 2 * np.pi * y / ny, 2 * np.pi * z / nz
    u0 = 0.02
    rng = np.random.default_rng(seed)
    vel = np.stack([u0 * np.sin(kx) * np.cos(ky) * np.cos(kz),
                    -u0 * np.cos(kx) * np.sin(ky) * np.cos(kz),
                    0.3 * u0 * np.sin(kz + kx)], axis=-1)
    vel += 1e-3 * rng.standard_normal(vel.shape)
    rho = 1.0 + 0.01 * np.cos(kx) * np.cos(ky) + 1e-3 * rng.standard_normal(rho_shape(shape))
    return rho, UNITS.velocity_to_si(vel)


def rho_shape(shape):
    return (shape[2], shape[1], shape[0])


def particles(shape, generic):
    """SI (positions, velocities, omegas, radii) of :data:`SPHERES` scaled to ``shape``."""
    scale = np.array([shape[0] / 32.0, shape[1] / 32.0, shape[2] / 8.0])
    cells = SPHERES[:, :3] * scale
    if generic:
        cells = cells + np.array([1 / 3, np.sqrt(2) - 1, 1 / 7])
    rng = np.random.default_rng(7)
    n = len(cells)
    vel_lu = 5e-3 * rng.standard_normal((n, 3))
    om_lu = 1e-3 * rng.standard_normal((n, 3))
    return ((cells + 0.5) * DX, UNITS.velocity_to_si(vel_lu),
            UNITS.angular_velocity_to_si(om_lu), SPHERES[:, 3] * DX)


def split_row_report(par, ser, diff):
    """Where decomposed and serial populations differ when x is decomposed.

    The serial kernel takes the PSM collision for a whole row (z, y) as soon as one cell of
    the row is solid, and the plain BGK collision otherwise; for a fluid cell both give the
    same value up to fast-math reassociation (1 ulp). An x face cuts rows, so a fluid cell
    whose serial row has a solid but whose local part of the row (ghosts included) has none
    takes the BGK path in the decomposed run: counted in ``differing_cells_in_split_rows``.
    """
    from lbm.parallel import block_range
    nx = par.shape[0]
    px = par.dims[0]
    solid = ser._eps.sum(axis=0) > 0                    # (nz, ny, nx)
    row_has = solid.any(axis=2)                         # (nz, ny)
    bad = np.argwhere(diff.max(axis=0) > 0)             # (k, 3) z, y, x
    split = 0
    for z, y, x in bad:
        for b in range(px):
            x0, x1 = block_range(nx, px, b)
            if x0 <= x < x1:
                cols = np.arange(x0 - 1, x1 + 1) % nx
                if row_has[z, y] and not solid[z, y, cols].any():
                    split += 1
    return {"differing_cells": int(len(bad)), "differing_cells_in_split_rows": split,
            "differing_cells_solid": int(solid[tuple(bad.T)].sum()) if len(bad) else 0}


def unstable_counts(comm, par, ser):
    """One more step of the decomposed lattice ``par`` and of the serial ``ser`` (rank 0,
    else None) with the Mach limit at the median speed of ``ser``'s fluid cells, so that
    about half of them fail the instability check. Returns (collective) the per-plane counts
    of unstable cells summed over the ranks, and on rank 0 the serial ones (else None).
    ``par`` checks nothing in that step (its ``check_every`` is set to 0 for it)."""
    mach = None
    if ser is not None:
        u = ser.units.velocity_to_lu(ser.velocity_si())
        speed = np.sqrt((u**2).sum(axis=-1))[ser.fluid_cells()]
        mach = float(np.median(speed)) / np.sqrt(CS2)
    mach = comm.bcast(mach, root=0)
    par.mach_limit = mach
    check_every, par.check_every = par.check_every, 0
    par.step(1)
    par.check_every = check_every
    counts = np.empty_like(par._stats)
    comm.Allreduce(par._stats, counts, op=MPI.SUM)
    if ser is None:
        return counts, None
    ser.mach_limit = mach
    with contextlib.suppress(LatticeInstability):
        ser.step(1)
    return counts, ser._stats.copy()


def raise_on_every_rank(comm, par):
    """One more step of ``par`` with its check on, at the limit :func:`unstable_counts` set:
    every rank must raise. Returns (collective) the ranks' messages (None for a rank that did
    not raise) on rank 0, else None, and the step's count of unstable cells over the ranks,
    which the message of a rank that counted some must give."""
    par.check_every = 1
    message = None
    try:
        par.step(1)
    except LatticeInstability as err:
        message = str(err)
    counts = np.empty_like(par._stats)
    comm.Allreduce(par._stats, counts, op=MPI.SUM)
    return comm.gather(message, root=0), float(counts.sum())


def momentum_l1(ser):
    """sum over cells of |rho u| (per component, max): the scale of the summation error."""
    rho = ser.density_lu()
    u = ser.units.velocity_to_lu(ser.velocity_si())
    return float(np.abs(rho[..., None] * u).sum(axis=(0, 1, 2)).max())


def run_case(comm, name, shape, steps, dims, precision, collision, spheres, generic, body,
             origin=False, scheme="pull"):
    rank = comm.Get_rank()
    rho, vel = initial_fields(shape)
    par = ParallelFluid(shape, UNITS, comm=comm, dims=dims, precision=precision,
                        collision=collision, walls=False, check_every=50, scheme=scheme)
    par.set_equilibrium(rho, vel)
    ser = None
    if rank == 0:
        ser = FluidSolver(shape, UNITS, precision=precision, collision=collision, walls=False,
                          scheme=scheme)
        ser.set_equilibrium(rho, vel)
    if spheres:
        p = particles(shape, generic)
        par.set_particles(*p)
        if ser is not None:
            ser.set_particles(*p)
    if body:
        fb = UNITS.force_to_si(np.array([2e-6, -1e-6, 5e-7])) / DX**3
        par.set_body_force(fb)
        if ser is not None:
            ser.set_body_force(fb)
    par.step(steps)
    mass = par.fluid_mass_lu()
    mom = par.fluid_momentum_lu()
    f_par = par.gather_populations()
    fp = par.particle_forces_lu() if spheres else None       # collective calls
    fp_si = par.particle_forces_si() if spheres else None
    out = None
    if rank == 0:
        ser.step(steps)
        f_ser = ser._populations()
        diff = np.abs(f_par.astype(np.float64) - f_ser.astype(np.float64))
        out = {"case": name, "ranks": comm.Get_size(), "dims": list(par.dims),
               "shape": list(shape), "steps": steps, "precision": precision,
               "collision": collision, "spheres": bool(spheres), "generic": bool(generic),
               "populations_bitwise_equal": bool(np.array_equal(f_par, f_ser)),
               "populations_max_abs_diff": float(diff.max()),
               "populations_max_abs": float(np.abs(f_ser).max()),
               "mass_rel_diff": abs(mass - ser.fluid_mass_lu()) / ser.fluid_mass_lu(),
               "momentum_abs_diff": float(np.abs(mom - ser.fluid_momentum_lu()).max()),
               "momentum_l1_lu": momentum_l1(ser),
               "halo_bytes_per_step_rank0": par.halo_bytes_per_step()}
        if origin:
            out.update(split_row_report(par, ser, diff))
        if spheres:
            fs = ser._particle_force
            scale = np.abs(fs).max(axis=0)
            out["force_max_abs_lu"] = float(scale[:3].max())
            out["force_rel_diff"] = float(np.abs(fp[:, :3] - fs[:, :3]).max() / scale[:3].max())
            out["torque_rel_diff"] = float(np.abs(fp[:, 3:] - fs[:, 3:]).max() / scale[3:].max())
            # the SI accessor (collective; rank 0's result) against the serial one
            si = ser.particle_forces_si()
            out["si_force_rel_diff"] = float(np.abs(fp_si - si).max() / np.abs(si).max())
    counts, counts_ser = unstable_counts(comm, par, ser)      # one more step of each
    messages, total = raise_on_every_rank(comm, par)
    if rank == 0:
        out["unstable_cells"] = float(counts_ser.sum())
        out["unstable_count_diff"] = float(np.abs(counts - counts_ser).sum())
        out["instability_messages"] = messages
        out["every_rank_raised_with_the_total"] = bool(
            all(m is not None for m in messages)
            and any(f"in {total:.0f} cells" in m for m in messages))
        bound = {"fluid": 0.0, "psm": 0.0, "psm_generic": 1e-12}[name]
        mass_bound, momentum_rel, force_rel = 1e-13, 1e-11, 1e-13 if not generic else 1e-11
        if spheres and par.dims[0] > 1:
            bound = max(bound, 1e-13 * out["populations_max_abs"])
            if precision == "fp32":
                # the x faces' row-path differences of split_row_report are float32 ulps
                # here, which the 200 steps carry on: measured (2x1 and 2x2) populations 3,
                # momentum 3.6 and forces 7.6 float32 epsilons, mass 2.8e-12
                rel = 16 * float(np.finfo(np.float32).eps)
                bound = rel * out["populations_max_abs"]
                mass_bound, momentum_rel, force_rel = 2e-10, rel, 4 * rel
        # the counts of unstable cells: equal where the populations are, else to 2 cells
        ok = (out["populations_max_abs_diff"] <= bound
              and out["unstable_count_diff"] <= (0.0 if bound == 0.0 else 2.0)
              and out["every_rank_raised_with_the_total"]
              and out["unstable_cells"] > 0.0
              and out["mass_rel_diff"] < mass_bound
              and out["momentum_abs_diff"] <= momentum_rel * out["momentum_l1_lu"])
        if spheres:
            ok = (ok and out["force_rel_diff"] < force_rel and out["torque_rel_diff"] < force_rel
                  and out["si_force_rel_diff"] < force_rel)
        out["bound_populations_abs"] = bound
        out["ok"] = bool(ok)
    return out


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--shape", default="32x32x8")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--dims", default=None,
                   help="comma list of PXxPY decompositions to run in turn (default: y only)")
    p.add_argument("--cases", default="fluid,psm,psm_generic")
    p.add_argument("--scheme", default="pull", choices=("pull", "aa"),
                   help="lattice storage of both solvers (aa: y blocks only)")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    shape = tuple(int(v) for v in args.shape.split("x"))
    all_dims = ([tuple(int(v) for v in d.split("x")) for d in args.dims.split(",")]
                if args.dims else [None])
    spec = {"fluid": ("fp64", "bgk", False, False, False),
            "psm": ("fp64", "bgk", True, False, False),
            "psm_generic": ("fp32", "trt", True, True, True)}
    results = []
    for dims in all_dims:
        for name in args.cases.split(","):
            prec, coll, spheres, generic, body = spec[name]
            res = run_case(comm, name, shape, args.steps, dims, prec, coll, spheres, generic,
                           body, scheme=args.scheme)
            if spheres and dims is not None and dims[0] > 1:
                # where do the differences come from? after one step, before they spread
                first = run_case(comm, name, shape, 1, dims, prec, coll, spheres, generic,
                                 body, origin=True)
                if res is not None:
                    res["first_step"] = {k: v for k, v in first.items()
                                         if k.startswith("differing") or k.endswith("diff")}
                    res["ok"] = res["ok"] and first["ok"]
            results.append(res)
    ok = True
    if comm.Get_rank() == 0:
        ok = all(r["ok"] for r in results)
        print(json.dumps({"ok": ok, "cases": results}), flush=True)
    ok = comm.bcast(ok, root=0)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
