"""The ``demlbm`` command: one subcommand per experiment or tool.

Every experiment takes a TOML file in SI units (see ``examples/``); the
heavy imports happen inside the subcommand so that ``demlbm info`` works even
when a dependency is missing.
"""

from __future__ import annotations

import argparse
import json
import math
import numbers
import os
import signal
import sys
from pathlib import Path

_SERIAL_ONLY = ("prepare", "biaxial", "bvalue", "compare", "demo")
"""Subcommands that run on one MPI rank only; ``biaxial --mode coupled`` is the exception
(LIGGGHTS and the decomposed lattice on all ranks, :mod:`coupler.coupled_run`)."""


def _rank() -> str:
    """This process's MPI rank, from the launcher's environment ("0" without mpirun)."""
    return os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0"))


def _print_json_once(obj: dict) -> None:
    """Print the summary on MPI rank 0 only (every rank of a parallel run has it)."""
    if _rank() == "0":
        _print_json(obj)


def _print_json(obj: dict) -> None:
    """``obj`` as strict JSON: NaN and infinities (a quantity not measured) become null."""
    print(json.dumps(_finite_or_null(obj), indent=2, sort_keys=False, default=float,
                     allow_nan=False))


def _finite_or_null(obj):
    if hasattr(obj, "tolist"):          # numpy arrays and scalars
        obj = obj.tolist()
    if isinstance(obj, dict):
        return {key: _finite_or_null(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_null(value) for value in obj]
    if isinstance(obj, numbers.Real) and not isinstance(obj, numbers.Integral):
        return float(obj) if math.isfinite(obj) else None   # numpy's floats too
    return obj


def _cmd_info(args: argparse.Namespace) -> int:
    from coupler.info import collect_info, format_info

    report = collect_info()
    if args.json:
        _print_json(report)
    else:
        print(format_info(report))
    return 0 if report["ok"] else 1


def _validation_cases() -> dict:
    """All validation cases by name: DEM contact checks and LBM cases."""
    from coupler.contact_checks import CASES as CONTACT_CASES
    from lbm.validation import CASES as LBM_CASES

    return {**CONTACT_CASES, **LBM_CASES}


def _cmd_validate(args: argparse.Namespace) -> int:
    from coupler.validation_report import format_result

    cases = _validation_cases()
    names = list(cases) if args.case == "all" else [args.case]
    unknown = [n for n in names if n not in cases]
    if unknown:
        print(
            f"demlbm validate: unknown case {unknown[0]!r}; choose one of: all, "
            + ", ".join(sorted(cases)),
            file=sys.stderr,
        )
        return 2
    options = {}
    if args.solid_fraction is not None:
        options["solid_fraction"] = args.solid_fraction
    if args.cells_per_diameter is not None:
        options["cells_per_diameter"] = args.cells_per_diameter
    if options and names != ["drag"]:
        print("demlbm validate: --solid-fraction/--cells-per-diameter apply to 'drag' only",
              file=sys.stderr)
        return 2
    try:
        results = [cases[name](reduced=args.reduced, **options) for name in names]
    except ValueError as err:
        if not options:
            raise
        # the drag case refuses the values it was given (the solver too: a sphere that
        # reaches its own periodic image at a coarse --cells-per-diameter)
        print(f"demlbm validate drag: {err}", file=sys.stderr)
        return 2
    if args.json:
        payload = results[0].to_dict() if len(results) == 1 else {
            "case": "all",
            "passed": all(r.passed for r in results),
            "results": [r.to_dict() for r in results],
        }
        _print_json(payload)
    else:
        for result in results:
            print(format_result(result))
    return 0 if all(r.passed for r in results) else 1


def _cmd_prepare(args: argparse.Namespace) -> int:
    from coupler.config import load_config
    from coupler.prepare import run_prepare

    summary = run_prepare(load_config(args.config))
    if args.json:
        _print_json(summary)
    else:
        print(f"specimen: {summary['particles']} particles, porosity "
              f"{summary['porosity']:.4f} (target {summary['target_porosity']:.4f}), p' "
              f"{summary['p_final']:.4g} Pa, C_s {summary['compressibility_drained']:.3g} "
              f"1/Pa, in equilibrium: {summary['equilibrium']}\n  {summary['output']}")
    return 0


def _cmd_biaxial(args: argparse.Namespace) -> int:
    from coupler.config import load_config

    config = load_config(args.config)
    if args.mode == "coupled":
        from coupler.undrained import run_undrained_biaxial

        summary = run_undrained_biaxial(config, restart=args.restart)
    else:
        from coupler.biaxial import run_biaxial

        summary = run_biaxial(config, mode=args.mode)
    if args.json:
        _print_json_once(summary)
    elif _rank() == "0":
        fluid = ("" if args.mode != "coupled" else
                 f", pore pressure {summary['pore_pressure_final']:.4g} Pa")
        print(f"biaxial {args.mode}: axial strain {summary['axial_strain']:.4g}, p' "
              f"{summary['p_final']:.4g} Pa, q {summary['q_final']:.4g} Pa{fluid}\n"
              f"  {summary['output']}")
    return 0


def _cmd_bvalue(args: argparse.Namespace) -> int:
    from coupler.bvalue import run_bvalue_sweep
    from coupler.config import load_config

    summary = run_bvalue_sweep(load_config(args.config), compressibilities=args.compressibility)
    if args.json:
        _print_json(summary)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from coupler.compare import run_comparison
    from coupler.config import load_config

    summary = run_comparison(load_config(args.config), compressibilities=args.compressibility)
    if args.json:
        _print_json(summary)
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from coupler.plots import plot_file

    for path in plot_file(Path(args.result)):
        print(path)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from coupler.demo import run_demo

    return run_demo(Path(args.config))


def _cmd_bench(args: argparse.Namespace) -> int:
    """``bench lbm``: one-process kernel benchmark; with ``--ranks`` (other than 1) the MPI
    strong-scaling benchmark of :mod:`benchmarks.scaling` (it launches mpirun itself).
    ``bench coupled``: strong scaling of the coupled run (:mod:`benchmarks.coupled_scaling`)."""
    if args.target == "coupled":
        from benchmarks.coupled_scaling import main as bench_coupled

        return bench_coupled(args.rest)
    if args.target != "lbm":
        print(f"demlbm bench: unknown target {args.target!r}; choose 'lbm' or 'coupled'",
              file=sys.stderr)
        return 2
    ranks_parser = argparse.ArgumentParser(add_help=False)
    ranks_parser.add_argument("--ranks", default="1")
    if ranks_parser.parse_known_args(args.rest)[0].ranks.strip() != "1":
        from benchmarks.scaling import main as bench_scaling

        return bench_scaling(args.rest)
    from benchmarks.lbm_bench import main as bench_lbm

    return bench_lbm(args.rest)


def _compressibility_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            "--compressibility expects comma-separated numbers in 1/Pa, "
            f"e.g. 9.65e-7,2.7e-6 ({err})"
        ) from err
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError("--compressibility values must be positive (1/Pa)")
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="demlbm",
        description="Coupled DEM-LBM simulator of the undrained biaxial test (Johnson et al.).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="versions of LIGGGHTS, numba, numpy, MPI; what is missing")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("validate", help="run a validation case against its reference")
    p.add_argument("case", help="case name (an unknown one lists them all), or 'all'")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--reduced", action="store_true", help="small, fast version of the case")
    p.add_argument("--solid-fraction", type=float, default=None, help="drag case only")
    p.add_argument("--cells-per-diameter", type=float, default=None, help="drag case only")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("prepare", help="prepare and consolidate a specimen")
    p.add_argument("config")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_prepare)

    p = sub.add_parser("biaxial", help="biaxial test: DEM-CV, drained, or coupled undrained")
    p.add_argument("config")
    p.add_argument("--mode", choices=["cv", "drained", "coupled"], required=True)
    p.add_argument("--restart", action="store_true",
                   help="continue a coupled run from its last checkpoint, with its settings")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_biaxial)

    p = sub.add_parser("bvalue", help="Skempton B-value test of the saturated specimen")
    p.add_argument("config")
    p.add_argument("--compressibility", type=_compressibility_list, default=None,
                   help="comma-separated fluid compressibilities, 1/Pa (default: Table 2)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bvalue)

    p = sub.add_parser("compare", help="DEM-CV and DEM-LBM side by side (Figs. 5-10)")
    p.add_argument("config")
    p.add_argument("--compressibility", type=_compressibility_list, default=None,
                   help="comma-separated fluid compressibilities of the DEM-LBM runs, 1/Pa "
                   "(default: [fluid]'s)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("plot", help="redraw the figures of a result file")
    p.add_argument("result")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("demo", help="the small demo case end to end")
    p.add_argument("--config", default=str(Path(__file__).resolve().parent.parent
                                           / "examples" / "demo.toml"))
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("bench", help="performance benchmarks (JSON)")
    p.add_argument("target", help="'lbm' (lattice kernels; --ranks: MPI strong scaling) or "
                   "'coupled' (the coupled run on --ranks)")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options of the benchmark")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. Errors the user can fix (configuration, a missing prepared
    specimen, an unstable run) end with their message and a non-zero status; the run's
    files written so far stay in its output directory. A coupled run stopped by SIGINT,
    SIGTERM or SIGUSR1 writes a checkpoint first and ends with 128 + the signal's number
    (:mod:`coupler.interrupt`). On several MPI ranks any error ends every rank."""
    from coupler.checkpoint import CheckpointError
    from coupler.config import ConfigError
    from coupler.coupling import CoupledInstability
    from coupler.interrupt import RunInterrupted
    from coupler.output import ResultFileError
    from coupler.threading_layer import prefer_openmp
    from lbm.errors import LatticeInstability

    prefer_openmp()
    args = build_parser().parse_args(argv)
    if args.command == "biaxial" and args.restart and args.mode != "coupled":
        print(f"demlbm biaxial: --restart continues a coupled run from its checkpoint; a "
              f"'{args.mode}' run has none and starts again from the specimen: run it without "
              "--restart", file=sys.stderr)
        return 2
    ranks = int(os.environ.get("OMPI_COMM_WORLD_SIZE", os.environ.get("PMI_SIZE", "1")))
    parallel = args.command == "biaxial" and args.mode == "coupled"
    if ranks > 1 and args.command in _SERIAL_ONLY and not parallel:
        print(f"demlbm {args.command}: started on {ranks} MPI ranks, but only 'biaxial --mode "
              "coupled' runs on several ranks (every rank would run the same case and write "
              "the same files); run it without mpirun. What runs in parallel: docs/cluster.md",
              file=sys.stderr)
        return 2
    if ranks > 1:
        sys.excepthook = _abort_after_traceback
    try:
        return args.func(args)
    except RunInterrupted as err:   # raised on every rank at the same step
        if _rank() == "0":
            print(f"demlbm {args.command}: {err}", file=sys.stderr)
        return 128 + err.signum
    except (ConfigError, FileNotFoundError, ResultFileError, CheckpointError) as err:
        print(f"demlbm {args.command}: {err}", file=sys.stderr)
        code = 2
    except (LatticeInstability, CoupledInstability) as err:
        print(f"demlbm {args.command}: run stopped, unstable: {err}", file=sys.stderr)
        code = 3
    except KeyboardInterrupt:
        print(f"demlbm {args.command}: interrupted", file=sys.stderr)
        code = 128 + signal.SIGINT
    if ranks > 1:
        _abort_all_ranks(code)
    return code


def _abort_all_ranks(code: int) -> None:
    """End every MPI rank: an error may stop one rank alone (rank 0's file I/O), and the
    others would wait for it in their next collective call for ever."""
    sys.stdout.flush()
    sys.stderr.flush()
    from mpi4py import MPI

    MPI.COMM_WORLD.Abort(code)


def _abort_after_traceback(kind, value, traceback) -> None:
    """``sys.excepthook`` on several MPI ranks: the traceback, then :func:`_abort_all_ranks`."""
    sys.__excepthook__(kind, value, traceback)
    _abort_all_ranks(1)


if __name__ == "__main__":
    sys.exit(main())
