"""``examples/fluid_in_contacts.py``: two spheres pressed into each other and drawn apart in
a periodic box. Invariant: the box keeps its fluid mass, so the fluid-fraction weighted
(pore) and covering weighted (inside the particles) mean pressures, times their weights,
sum to zero: to 1e-3 of the larger term (measured 2e-5 to 1.4e-4; the spheres' volume is
taken as 4/3 pi R^3, which their mapped covering only approaches). Measured with it: the
fluid inside the particles gains pressure while the contact closes (84 Pa at an overlap of
2% of the diameter, the pores -1.4 Pa), and loses it again as the contact opens (-22 Pa
when they touch again)."""

import importlib.util
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "fluid_in_contacts.py"


def _example():
    spec = importlib.util.spec_from_file_location("fluid_in_contacts", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_closing_contact_squeezes_the_fluid_inside_the_particles_and_the_box_keeps_its_mass():
    example = _example()
    readings = example.probe("contact", 4e-5)
    cells = float(np.prod(example.SHAPE))
    covered = 2 * 4.0 / 3.0 * np.pi * example.RADIUS_CELLS**3   # two spheres, cells
    for _, pore, inside in readings[1:]:
        mass_terms = ((cells - covered) * pore, covered * inside)
        assert abs(sum(mass_terms)) < 1e-3 * abs(mass_terms[1])
    peak = max(readings, key=lambda r: r[2])
    assert peak[0] == example.STEPS // 2 and peak[2] > 50.0 * abs(peak[1])
    assert readings[-1][2] < 0.5 * peak[2]
