"""The README's example of the `lbm` package on its own runs as printed, and what it prints is
the undrained response it illustrates."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
SECTION = "## The `lbm` package on its own"


def _lbm_example() -> str:
    text = README.read_text()
    start = text.index(SECTION)
    end = text.index("\n## ", start + len(SECTION))
    blocks = re.findall(r"```python\n(.*?)```", text[start:end], re.S)
    assert len(blocks) == 1, "the lbm section has one python example"
    return blocks[0]


def test_readme_lbm_example_runs_and_conserves_the_fluid_mass_it_compresses(capsys):
    """The example compresses a closed box of fluid (two y platens moving in at 1e-3 m/s for
    100 steps). Mass inside the platens is conserved (the undrained constraint, to 1e-12
    relative), and the mean pressure it prints is the rise (V0/V - 1)/beta of that compression
    (within 2%, the tolerance of the `compression` validation case; 0.3% when written)."""
    code = _lbm_example()
    step = "solver.step(100)"
    assert code.count(step) == 1
    code = code.replace(step, "mass_before, volume_before = solver.fluid_mass_lu(), "
                              f"solver.pore_volume_si()\n{step}")
    names: dict = {}
    exec(compile(code, str(README), "exec"), names)
    assert capsys.readouterr().out.strip(), "the example prints its results"

    solver, units = names["solver"], names["units"]
    assert abs(solver.fluid_mass_lu() / names["mass_before"] - 1.0) < 1e-12

    assert solver.pore_volume_si() < names["volume_before"]
    expected = (names["volume_before"] / solver.pore_volume_si() - 1.0) / units.beta
    assert abs(solver.mean_pressure_si() / expected - 1.0) < 0.02
