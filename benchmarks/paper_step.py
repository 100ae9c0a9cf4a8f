"""Cost of one lattice step of the paper's full case (9409 spheres, Table 1 grid), as JSON.

The lattice is sized by the coupled run's own rule (``coupler.fluid.lattice_box``) for a
101.5 um specimen; the spheres sit on a jittered 97 x 97 grid (the cost of mapping and of the
PSM kernel, not the mechanics). Reports seconds per LBM step (mapping + collide-stream +
force sums), the mapping part, the number of mappings and the peak memory. ``--drift``
moves every sphere that many cells per LBM step (random directions), so that a config's
``[coupling] remap_distance`` re-maps at the intervals of a run; 0 keeps them still, and
they are mapped at every step only with ``remap_distance = 0``. Run:
``python -m benchmarks.paper_step``.
"""

import argparse
import json
import resource
import time

import numpy as np

from coupler.config import load_config
from coupler.fluid import fluid_units, lattice_box, make_solver
from coupler.threading_layer import prefer_openmp, running_layer
from lbm.solver import PlatenState


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.paper_step")
    parser.add_argument("--config", default="examples/paper.toml")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--drift", type=float, default=0.0,
                        help="cells each sphere moves per LBM step (default 0: still)")
    args = parser.parse_args(argv)
    prefer_openmp()  # the layer of a demlbm run
    cfg = load_config(args.config)
    units = fluid_units(cfg)
    side = 101.5e-6
    walls = (0.0, side, 0.0, side)
    shape, origin = lattice_box(cfg, walls, cfg.biaxial.axial_strain_final)
    solver = make_solver(cfg, units, shape, origin)
    solver.set_platens(PlatenState(position=np.array(walls), velocity=np.zeros(4)))
    rng = np.random.default_rng(1)
    n = 9409
    d = rng.uniform(0.71e-6, 1.42e-6, n)
    # a jittered grid of 97 x 97 centres filling the specimen (mapping cost, not mechanics)
    g = np.arange(97) * side / 97 + side / 194
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)[:n]
    xy += rng.uniform(-0.05e-6, 0.05e-6, (n, 2))
    pos = np.column_stack([xy, np.full(n, cfg.specimen.thickness / 2)])
    heading = rng.standard_normal((n, 3))
    drift = args.drift * units.dx * heading / np.linalg.norm(heading, axis=1, keepdims=True)
    solver.set_particles(pos, np.zeros((n, 3)), np.zeros((n, 3)), d / 2)
    solver.step(2)
    t0 = time.perf_counter()
    m0 = solver.time_split["mapping"]
    mappings0 = solver.mapping.mappings
    for k in range(args.steps):
        solver.set_particles(pos + k * drift, np.zeros((n, 3)), np.zeros((n, 3)), d / 2)
        solver.step(1)
        solver.particle_forces_si()
    dt_step = (time.perf_counter() - t0) / args.steps
    mapping = (solver.time_split["mapping"] - m0) / args.steps
    print(json.dumps({"shape": shape, "cells": int(np.prod(shape)), "particles": n,
                      "seconds_per_lbm_step": dt_step, "mapping_seconds_per_step": mapping,
                      "drift_cells_per_step": args.drift,
                      "remap_distance": cfg.coupling.remap_distance,
                      "mappings": solver.mapping.mappings - mappings0,
                      "precision": cfg.fluid.precision, "threading_layer": running_layer(),
                      "max_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
                      "lbm_dt": units.dt, "tau": units.tau}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
