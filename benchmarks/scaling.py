"""Strong scaling of the decomposed lattice (:mod:`lbm.parallel`) over MPI ranks, JSON report.

``main(argv)`` launches one ``mpirun -np R`` per rank count in ``--ranks`` (each rank with one
numba thread, ``NUMBA_NUM_THREADS=1``) on this module's worker (``--worker``), which times
``ParallelFluid.step`` on the same global grid. Per rank count it reports MLUPS (total and per
rank), the speed-up and parallel efficiency against the smallest rank count, and the time in
the halo exchange (pack + ``Isend/Irecv/Waitall`` + unpack; ``halo_wait`` is the Waitall part,
which also absorbs load imbalance between ranks).

Weak-scaling model (from the measured per-rank figures, no other input except the network
parameters, which are stated as assumptions)::

    T_step(P) = t_cell * N_local + halo_bytes(N_local) / B_halo + 4 * latency

``t_cell`` is the kernel seconds per cell update at the largest measured rank count (memory
bandwidth per rank shrinks as ranks share a socket, so the value at more ranks per node is
the honest one). ``B_halo``: on one node the measured halo bytes / seconds of 10 isolated
exchanges (all ranks start together after a barrier: pack + shared-memory transfer +
unpack, no load imbalance; ``halo_gb_s``), between nodes ``--network-gb-s`` (assumed).
Inside a step, ``halo_wait`` also contains the time a rank waits for a slower neighbour
(``halo_gb_s_in_step`` is therefore a lower bound only). The model is
evaluated for a fixed block per rank (weak) and for the paper's 825 x 825 x 13 lattice cut
along y (strong projection).

MLUPS = cells * steps / wall seconds / 1e6 (wall between barriers, best of ``--repetitions``).
Run as ``python -m benchmarks.scaling [--json]``; the lead wires ``demlbm bench lbm --ranks``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from lbm.launch import ROOT, parallel_command

DEFAULT_SHAPE = (512, 512, 12)     # 3.1 M cells, a thin slab like the paper's 825 x 825 x 13
PAPER_SHAPE = (825, 825, 13)


def _parse_shape(text):
    dims = tuple(int(p) for p in text.lower().split("x") if p)
    if len(dims) == 1:
        dims = dims * 3
    if len(dims) != 3 or min(dims) < 4:
        raise argparse.ArgumentTypeError(f"--shape {text!r}: give N or NXxNYxNZ, each >= 4")
    return dims


def build_parser():
    p = argparse.ArgumentParser(prog="python -m benchmarks.scaling",
                                description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object (default: table "
                   "and the JSON)")
    p.add_argument("--ranks", default="1,2", help="comma list of rank counts (default 1,2)")
    p.add_argument("--shape", type=_parse_shape, default=DEFAULT_SHAPE,
                   help="global grid NXxNYxNZ (default 512x512x12)")
    p.add_argument("--kind", choices=("bgk", "psm"), default="bgk",
                   help="bgk: fluid only; psm: plus a paper-like monolayer of spheres")
    p.add_argument("--precision", choices=("fp64", "fp32"), default="fp64")
    p.add_argument("--dims", default=None,
                   help="PXxPY for every rank count (default: lbm.parallel.default_dims)")
    p.add_argument("--steps", type=int, default=5, help="steps per repetition")
    p.add_argument("--repetitions", type=int, default=3)
    p.add_argument("--threads", type=int, default=1, help="numba threads per rank (default 1)")
    p.add_argument("--network-gb-s", type=float, default=10.0,
                   help="assumed inter-node bandwidth for the model (default 10 GB/s, ~100 Gb/s)")
    p.add_argument("--latency-us", type=float, default=2.0,
                   help="assumed message latency for the model (default 2 us)")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    return p


# ---- worker: runs inside mpirun ---------------------------------------------------------------
def _worker(args) -> int:
    from mpi4py import MPI

    from benchmarks.ours import make_units, particle_arrays
    from benchmarks.packing import paper_monolayer
    from lbm.parallel import ParallelFluid

    comm = MPI.COMM_WORLD
    shape = args.shape
    dims = tuple(int(v) for v in args.dims.split("x")) if args.dims else None
    units = make_units()
    fluid = ParallelFluid(shape, units, comm=comm, dims=dims, precision=args.precision,
                          walls=False)
    fluid.set_equilibrium(1.0, 0.0)
    bed = None
    if args.kind == "psm":
        nx, ny, _ = shape
        n = int(round(nx * ny * 9409 / 825.0**2))     # the paper's spheres per area
        centres, radii = paper_monolayer(max(n, 1), shape)
        radii = np.minimum(radii, 0.5 * shape[2] - 0.6)
        fluid.set_particles(*particle_arrays(centres, radii))
        bed = {"spheres": int(len(centres)), "radius_cells": [float(radii.min()),
                                                              float(radii.max())]}
    fluid.step(2)                                     # compile / load cache, touch both grids
    best = None
    for _ in range(args.repetitions):
        before = dict(fluid.time_split)
        comm.Barrier()
        t0 = time.perf_counter()
        fluid.step(args.steps)
        comm.Barrier()
        wall = time.perf_counter() - t0
        split = {k: (fluid.time_split[k] - before[k]) / args.steps for k in before}
        wall = comm.allreduce(wall, op=MPI.MAX)
        if best is None or wall < best[0]:
            best = (wall, split)
    wall, split = best
    # the exchange alone, every rank starting together: its cost without load imbalance
    iso = 0.0
    for _ in range(10):
        comm.Barrier()
        t0 = time.perf_counter()
        fluid.exchange()
        iso += time.perf_counter() - t0
    iso = comm.allreduce(iso / 10, op=MPI.MAX)
    splits = comm.gather(split, root=0)
    local_cells = comm.gather(int(np.prod(fluid.local_shape)), root=0)
    owned_cells = comm.gather(int(np.prod(fluid.owned)) * shape[2], root=0)
    halo_bytes = comm.gather(fluid.halo_bytes_per_step(), root=0)
    if comm.Get_rank() == 0:
        cells = int(np.prod(shape))
        ranks = comm.Get_size()
        per = {k: [s[k] for s in splits] for k in splits[0]}
        out = {"ranks": ranks, "dims": list(fluid.dims), "shape": list(shape),
               "cells": cells, "steps": args.steps, "repetitions": args.repetitions,
               "kind": args.kind, "precision": args.precision, "bed": bed,
               "seconds_per_step": wall / args.steps,
               "mlups": cells * args.steps / wall / 1e6,
               "mlups_per_rank": cells * args.steps / wall / 1e6 / ranks,
               "seconds_per_step_by_phase_max": {k: max(v) for k, v in per.items()},
               "seconds_per_step_by_phase_mean": {k: float(np.mean(v)) for k, v in per.items()},
               "local_cells_with_ghosts": local_cells, "owned_cells": owned_cells,
               "halo_bytes_per_step_per_rank": halo_bytes,
               "kernel_seconds_per_cell": float(np.mean(
                   [s["kernel"] / c for s, c in zip(splits, local_cells, strict=True)])),
               "loadavg": list(os.getloadavg())}
        h = out["seconds_per_step_by_phase_mean"]["halo"]
        out["halo_fraction_of_step"] = h / out["seconds_per_step"]
        out["halo_gb_s_in_step"] = (float(np.mean(halo_bytes)) / h / 1e9) if h > 0 else None
        out["halo_isolated_s"] = iso if ranks > 1 else 0.0
        out["halo_gb_s"] = (float(max(halo_bytes)) / iso / 1e9) if ranks > 1 else None
        print("SCALING_JSON " + json.dumps(out), flush=True)
    return 0


# ---- driver -------------------------------------------------------------------------------------
def _launch(ranks, args) -> dict:
    worker = ["-m", "benchmarks.scaling", "--worker", "--shape", "x".join(map(str, args.shape)),
              "--kind", args.kind, "--precision", args.precision, "--steps", str(args.steps),
              "--repetitions", str(args.repetitions)]
    if args.dims:
        worker += ["--dims", args.dims]
    cmd, env = parallel_command(ranks, worker, threads=args.threads,
                                mpi_options=("--bind-to", "none"))
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith("SCALING_JSON "):
            return json.loads(line[len("SCALING_JSON "):])
    raise RuntimeError(f"{' '.join(cmd)} failed (exit {proc.returncode}):\n"
                       f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")


def halo_bytes(shape, dims, item=8):
    """Bytes one rank sends per step: 5 populations per decomposed face (2 faces per axis)."""
    nx, ny, nz = shape
    px, py = dims
    lnx = -(-nx // px) + (2 if px > 1 else 0)
    lny = -(-ny // py) + (2 if py > 1 else 0)
    b = 0
    if px > 1:
        b += 2 * 5 * nz * lny * item
    if py > 1:
        b += 2 * 5 * nz * lnx * item
    return b


def model(runs, args) -> dict:
    """Weak- and strong-scaling model from the measured per-rank figures."""
    item = 8 if args.precision == "fp64" else 4
    last = runs[-1]
    t_cell = last["kernel_seconds_per_cell"]
    measured_bw = [r["halo_gb_s"] for r in runs if r.get("halo_gb_s")]
    node_bw = float(np.median(measured_bw)) * 1e9 if measured_bw else None
    net_bw = args.network_gb_s * 1e9
    lat = args.latency_us * 1e-6

    def t_step(local_shape, dims, bw):
        nx, ny, nz = local_shape
        cells = nx * ny * nz
        comm = 0.0
        if dims != (1, 1):
            comm = halo_bytes((nx * dims[0], ny * dims[1], nz), dims, item) / bw + 4 * lat
        return t_cell * cells, comm

    nx, ny, nz = args.shape
    block = (nx, max(ny // max(last["ranks"], 1), 2), nz)
    weak = []
    for p in (1, 2, 4, 8, 16, 64, 256):
        comp, comm = t_step(block, (1, p), net_bw)
        comp_n, comm_n = t_step(block, (1, p), node_bw) if node_bw else (comp, None)
        weak.append({"ranks": p, "block": list(block), "compute_s": comp,
                     "halo_s_network": comm, "efficiency_network": comp / (comp + comm),
                     "halo_s_node": comm_n,
                     "efficiency_node": None if comm_n is None else comp / (comp + comm_n)})
    strong = []
    px_, py_, pz_ = PAPER_SHAPE
    base = t_cell * px_ * py_ * pz_
    for p in (1, 2, 4, 8, 16, 32, 64, 103):
        local = (px_, -(-py_ // p), pz_)
        comp, comm = t_step(local, (1, p), net_bw)
        row = {"ranks": p, "rows_per_rank": local[1], "compute_s": comp,
               "halo_s_network": comm, "speedup_network": base / (comp + comm),
               "efficiency_network": base / (comp + comm) / p}
        if node_bw:
            _, comm_n = t_step(local, (1, p), node_bw)
            row.update(halo_s_node=comm_n, speedup_node=base / (comp + comm_n),
                       efficiency_node=base / (comp + comm_n) / p)
        strong.append(row)
    return {"t_cell_s": t_cell, "t_cell_from_ranks": last["ranks"],
            "node_halo_gb_s_measured": None if node_bw is None else node_bw / 1e9,
            "network_gb_s_assumed": args.network_gb_s, "latency_us_assumed": args.latency_us,
            "formula": "T = t_cell * N_local + halo_bytes / B + 4 * latency; halo_bytes = "
                       "2 faces * 5 populations * nz * nx_local * item per decomposed axis",
            "weak_fixed_block_y": weak, "strong_paper_825x825x13_y": strong,
            "halo_note": "_network: assumed network bandwidth only; _node: the measured "
                         "isolated exchange bandwidth (pack + shared-memory copy + unpack, "
                         "on this loaded machine), a pessimistic bound that includes the "
                         "packing cost every rank pays whatever the network",
            "caveat": "t_cell is per rank at the measured ranks per node; more ranks per node "
                      "share the memory bandwidth (the kernel is bandwidth bound), so t_cell "
                      "must be re-measured with a full node before trusting the projection"}


def run(args) -> dict:
    ranks = [int(r) for r in args.ranks.split(",") if r.strip()]
    if not ranks or min(ranks) < 1:
        raise SystemExit(f"benchmarks.scaling: --ranks {args.ranks!r}: positive integers")
    start = list(os.getloadavg())
    runs = [_launch(r, args) for r in ranks]
    base = runs[0]
    for r in runs:
        r["speedup"] = base["seconds_per_step"] / r["seconds_per_step"]
        r["efficiency"] = r["speedup"] * base["ranks"] / r["ranks"]
    return {"benchmark": "lbm strong scaling (lbm.parallel.ParallelFluid)",
            "shape": list(args.shape), "cells": int(np.prod(args.shape)), "kind": args.kind,
            "precision": args.precision, "threads_per_rank": args.threads,
            "cpus": os.cpu_count(), "loadavg_start": start, "runs": runs,
            "model": model(runs, args), "loadavg_end": list(os.getloadavg()),
            "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "note": "2-core machine shared with other jobs: ratios are only indicative "
                    "when the load average exceeds the core count"}


def format_table(rep) -> str:
    lines = [f"{rep['kind']} {rep['precision']} on {rep['shape']} ({rep['cells'] / 1e6:.2f} M "
             f"cells), {rep['threads_per_rank']} thread(s) per rank"]
    lines.append(f"{'ranks':>5} {'dims':>6} {'MLUPS':>7} {'/rank':>7} {'speedup':>7} "
                 f"{'eff':>5} {'halo ms':>8} {'wait ms':>8} {'halo %':>6}")
    for r in rep["runs"]:
        m = r["seconds_per_step_by_phase_mean"]
        lines.append(f"{r['ranks']:5d} {'x'.join(map(str, r['dims'])):>6} {r['mlups']:7.2f} "
                     f"{r['mlups_per_rank']:7.2f} {r['speedup']:7.2f} {r['efficiency']:5.2f} "
                     f"{1e3 * m['halo']:8.2f} {1e3 * m['halo_wait']:8.2f} "
                     f"{100 * r['halo_fraction_of_step']:6.1f}")
    lines.append(f"load average start {rep['loadavg_start']} end {rep['loadavg_end']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code. ``--worker`` is the per-rank part under mpirun."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.worker:
        return _worker(args)
    rep = run(args)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print(format_table(rep))
        print(json.dumps(rep, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
