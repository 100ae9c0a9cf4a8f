"""``demlbm demo`` / ``make demo``: the most useful real thing the project runs today.

Today that is the paper's contact law checked in LIGGGHTS (two-particle
cases for both material models), printed as a table.  The full chain
(prepare, DEM-CV, B-value, coupled biaxial) replaces it as it lands.
"""

from __future__ import annotations

from pathlib import Path


def run_demo(config_path: Path) -> int:
    from coupler.contact_checks import CASES

    print("demlbm demo: the paper's contact law (Eqs. 3-8, Table 1) checked in LIGGGHTS\n")
    header = f"{'case':<14}{'model':<12}{'measured':>12}{'reference':>12}{'rel_error':>11}  verdict"
    print(header)
    print("-" * len(header))
    ok = True
    for name, run in CASES.items():
        for model in ("hysteretic", "linear"):
            r = run(material=model)
            ok &= r.passed
            print(
                f"{name:<14}{model:<12}{r.measured:>12.5g}{r.reference:>12.5g}"
                f"{r.rel_error:>11.2e}  {'PASS' if r.passed else 'FAIL'}"
            )
    return 0 if ok else 1
