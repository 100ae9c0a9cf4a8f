"""Strong scaling of the coupled undrained biaxial run over MPI ranks, JSON report.

``main(argv)`` prepares the specimen of ``--config`` once (serially, into this benchmark's own
output directory ``--workdir``/<config name>, by default ``runs/bench_coupled/``, reused when
present), then runs the
user's command ``demlbm biaxial CONFIG --mode coupled --json`` to ``--strain`` axial strain,
once per rank count of ``--ranks`` (``mpirun -np R`` for R > 1, ``--threads`` numba threads
per rank), and reads each run's JSON summary. Per rank count it reports:

- ``seconds_per_step``: wall seconds per LBM step of the whole coupled loop (``total`` of the
  run's ``step_time_split``: everything one step costs, sampling and output included, the
  start-up excluded), ``lbm_steps_per_s`` and the speed-up / efficiency against the first
  rank count;
- ``step_time_split``: seconds per LBM step by part (rank 0): particle state out of
  LIGGGHTS, mapping, lattice (kernel, halo, force reduction, instability check), forces in,
  LIGGGHTS' substeps, platen control, Python glue;
- ``lattice_time_split``: the lattice part by its own parts (``halo`` is pack + exchange +
  unpack, ``halo_wait`` its Waitall share, which also absorbs load imbalance);
- ``halo_fraction_of_step`` and the load average, since on a shared machine a rank that
  loses its core shows up as halo wait.

The coupled step is the same physics on every rank count (:mod:`coupler.coupled_run`), so
the reported ``q_final`` / ``pore_pressure_final`` of the runs agree to the tolerance of
``tests/coupler/test_mpi_coupled.py``; they are printed for a glance, not checked here.
Run as ``python -m benchmarks.coupled_scaling [--json]`` or ``demlbm bench coupled``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
from pathlib import Path

from coupler.config import load_config, write_config
from coupler.prepare import SPECIMEN_H5
from lbm.launch import ROOT, parallel_command

BENCH_DIR = ROOT / "runs" / "bench_coupled"


def build_parser():
    p = argparse.ArgumentParser(prog="demlbm bench coupled",
                                description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print only the JSON object")
    p.add_argument("--config", default=str(ROOT / "examples" / "demo.toml"),
                   help="run configuration (default examples/demo.toml)")
    p.add_argument("--ranks", default="1,2", help="comma list of rank counts (default 1,2)")
    p.add_argument("--threads", type=int, default=1,
                   help="numba threads per rank (default 1, so ranks are compared alone)")
    p.add_argument("--strain", type=float, default=0.002,
                   help="axial strain of each timed run (default 0.002)")
    p.add_argument("--workdir", default=str(BENCH_DIR),
                   help="where the specimen and the runs go (default runs/bench_coupled)")
    return p


def bench_config(config_path: str, strain: float, workdir: str | Path = BENCH_DIR):
    """The user's config with this benchmark's output directory and final strain (snapshots
    and checkpoints beyond the short run dropped), and the TOML written for the runs."""
    config = load_config(config_path)
    if not 0 < strain <= config.biaxial.axial_strain_final:
        raise SystemExit(f"--strain must be in (0, {config.biaxial.axial_strain_final}] "
                         f"([biaxial] axial_strain_final of {config_path}), got {strain}")
    out = Path(workdir) / Path(config_path).stem
    out.mkdir(parents=True, exist_ok=True)
    config = dataclasses.replace(
        config,
        run=dataclasses.replace(config.run, output_dir=str(out)),
        biaxial=dataclasses.replace(
            config.biaxial, axial_strain_final=strain,
            snapshot_strains=[s for s in config.biaxial.snapshot_strains if s <= strain]),
    )
    return config, write_config(config, out / "bench.toml")


def _run(cmd, env, what: str) -> str:
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{what}: {' '.join(cmd)} failed (exit {proc.returncode}):\n"
                           f"{proc.stderr[-3000:]}")
    return proc.stdout


def timed_run(toml: Path, ranks: int, threads: int) -> dict:
    """One coupled run on ``ranks`` ranks; the figures of this benchmark from its summary."""
    cmd, env = parallel_command(ranks, ["-m", "coupler.cli", "biaxial", str(toml), "--mode",
                                        "coupled", "--json"], threads=threads)
    load_before = os.getloadavg()
    summary = json.loads(_run(cmd, env, f"coupled run on {ranks} rank(s)"))
    split = summary["step_time_split"]
    lattice = summary["lattice_time_split"]
    return {
        "ranks": ranks, "threads_per_rank": threads,
        "threading_layer": summary["threading_layer"],
        "lbm_steps": summary["lbm_steps"], "dem_substeps": summary["dem_substeps"],
        "seconds_per_step": split["total"], "lbm_steps_per_s": 1.0 / split["total"],
        "step_time_split": split, "lattice_time_split": lattice,
        "halo_fraction_of_step": lattice.get("halo", 0.0) / split["total"],
        "wall_clock_s": summary["wall_clock_s"],
        "q_final": summary["q_final"], "pore_pressure_final": summary["pore_pressure_final"],
        "loadavg_before_after": [load_before[0], os.getloadavg()[0]],
    }


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    ranks = [int(r) for r in args.ranks.split(",") if r.strip()]
    config, toml = bench_config(args.config, args.strain, args.workdir)
    if not (config.run.path / SPECIMEN_H5).is_file():
        cmd, env = parallel_command(1, ["-m", "coupler.cli", "prepare", str(toml)],
                                    threads=args.threads)
        _run(cmd, env, "preparing the specimen")
    runs = [timed_run(toml, r, args.threads) for r in ranks]
    base = runs[0]
    for run in runs:
        run["speedup"] = base["seconds_per_step"] / run["seconds_per_step"]
        run["efficiency"] = run["speedup"] * base["ranks"] / run["ranks"]
    report = {"config": str(args.config), "particles": config.specimen.n_particles,
              "axial_strain": args.strain, "precision": config.fluid.precision,
              "scheme": config.fluid.scheme, "cpu_count": os.cpu_count(), "runs": runs}
    if not args.json:
        print("ranks  s/step    steps/s  speed-up  lattice  halo    liggghts  mapping")
        for r in runs:
            s = r["step_time_split"]
            print(f"{r['ranks']:5d}  {r['seconds_per_step']:.5f}  {r['lbm_steps_per_s']:7.1f}"
                  f"  {r['speedup']:8.2f}  {s['lattice']:.5f}  "
                  f"{r['lattice_time_split'].get('halo', 0.0):.5f} {s['liggghts']:.5f}   "
                  f"{s['mapping']:.5f}")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
