"""``demlbm demo`` / ``make demo``: the paper's chain end to end on a small specimen.

1. the contact law checked in LIGGGHTS (two-particle cases, both material models);
2. specimen preparation (``demlbm prepare``), with the drained compressibility C_s;
3. DEM-CV biaxial test (``demlbm biaxial --mode cv``);
4. B-value test at two compressibilities (``demlbm bvalue``, Table 2 / Fig. 4);
5. undrained DEM-LBM biaxial test to a few percent strain (``--mode coupled``), drawn
   against DEM-CV (``demlbm compare``, Figs. 5-10);
then a summary table and where the results are.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

DEMO_BETAS = (2.4e-5, 7.39e-6)
"""Compressibilities of the demo's B-value test (two of the paper's five), 1/Pa."""
DEMO_COUPLED_STRAIN = 0.03
"""Axial strain of the demo's coupled test (DEM-CV runs to the config's final strain)."""


def _contact_table() -> bool:
    from coupler.contact_checks import CASES

    print("1. the paper's contact law (Eqs. 3-8, Table 1) checked in LIGGGHTS")
    header = f"   {'case':<14}{'model':<12}{'measured':>12}{'reference':>12}{'rel_error':>11}"
    print(header)
    ok = True
    for name, run in CASES.items():
        for model in ("hysteretic", "linear"):
            r = run(material=model, reduced=True)
            ok &= r.passed
            print(f"   {name:<14}{model:<12}{r.measured:>12.5g}{r.reference:>12.5g}"
                  f"{r.rel_error:>11.2e}  {'PASS' if r.passed else 'FAIL'}")
    return ok


def run_demo(config_path: Path) -> int:
    from coupler.biaxial import run_biaxial
    from coupler.bvalue import format_table, run_bvalue_sweep
    from coupler.compare import run_comparison
    from coupler.config import load_config
    from coupler.prepare import run_prepare

    start = time.perf_counter()
    config = load_config(config_path)
    ok = _contact_table()
    print("\n2. specimen preparation", flush=True)
    prep = run_prepare(config)
    print(f"   {prep['particles']} particles, porosity {prep['porosity']:.3f} (paper 0.15), "
          f"C_s = {prep['compressibility_drained']:.3e} 1/Pa, {prep['wall_clock_s']:.0f} s")
    print("\n3. DEM-CV biaxial test", flush=True)
    cv = run_biaxial(config, "cv")
    print(f"   to {100 * cv['axial_strain']:.1f}% strain: p' {cv['p_final']:.3g} Pa, "
          f"q {cv['q_final']:.3g} Pa, area change {cv['area_change_rel']:.1e}, "
          f"I = {cv['inertial_number']:.1e}, {cv['wall_clock_s']:.0f} s")
    print("\n4. B-value test", flush=True)
    bval = run_bvalue_sweep(config, DEMO_BETAS)
    print("   " + format_table(bval["results"]).replace("\n", "\n   "))
    print(f"\n5. undrained DEM-LBM biaxial test to {100 * DEMO_COUPLED_STRAIN:.0f}% strain",
          flush=True)
    short = dataclasses.replace(config, biaxial=dataclasses.replace(
        config.biaxial, axial_strain_final=DEMO_COUPLED_STRAIN,
        snapshot_strains=(0.0, DEMO_COUPLED_STRAIN)))
    comparison = run_comparison(short, [DEMO_BETAS[0]])
    row = comparison["results"][0]
    print(f"   beta {row['beta']:.3g}: max |q_LBM - q_CV| / q_CV below 4% strain = "
          f"{row['q_difference_below_4pct']:.3f}; final pore pressure "
          f"{row['pore_pressure_final']:.3g} Pa")
    print(f"\nresults in {config.run.path.resolve()} ({time.perf_counter() - start:.0f} s):")
    for path in sorted(config.run.path.glob("*.png")) + sorted(config.run.path.glob("*.h5")):
        print(f"   {path.name}")
    if not ok:
        print("some contact checks FAILED (see above)", file=sys.stderr)
    return 0 if ok else 1
