"""Skempton's pore-pressure parameter B and the fluid fractions it can count (Section 4.1).

Skempton (1954), incompressible grains, undrained isotropic loading::

    B = du / d(sigma) = 1 / (1 + n C_f / C_s)

with ``n`` the volume fraction of compressible pore fluid, ``C_f`` the fluid
compressibility (the lattice's beta, Eq. 19) and ``C_s`` the skeleton's drained
compressibility, (dV/V)/d(sigma'), measured on the same specimen.

Which ``n`` a lattice-Boltzmann specimen really has is the question behind the gap in
the paper's Table 2. Three candidates are reported side by side:

* ``n_2d``: the specimen's area porosity in the x-y plane (0.15 in the paper);
* ``n_3d``: the true fluid volume fraction of the periodic slab (spheres in a slab of
  thickness L_z leave far more than 15% of it to the fluid);
* ``n_lattice``: the fraction of the lattice volume inside the platens whose fluid
  density follows the pore pressure. The partially saturated cells method keeps
  populations in every cell, those covered by particles included; this is measured
  from the density change of the B-value test (:func:`lattice_fluid_fraction`).
"""

from __future__ import annotations

import numpy as np


def skempton_b(
    porosity: float, fluid_compressibility: float, skeleton_compressibility: float
) -> float:
    """B = 1 / (1 + n C_f / C_s), incompressible grains (Skempton 1954)."""
    if not (0.0 < porosity <= 1.0):
        raise ValueError(f"porosity must lie in (0, 1], got {porosity}")
    if not (fluid_compressibility > 0 and skeleton_compressibility > 0):
        raise ValueError(
            "compressibilities must be positive (1/Pa), got "
            f"C_f={fluid_compressibility}, C_s={skeleton_compressibility}"
        )
    return 1.0 / (1.0 + porosity * fluid_compressibility / skeleton_compressibility)


def slab_porosity(radii: np.ndarray, area: float, thickness: float) -> float:
    """Fluid volume fraction of a monolayer of spheres (radii, m) in a slab of ``area`` (m^2)
    and ``thickness`` (m)."""
    return 1.0 - float(np.sum(4.0 / 3.0 * np.pi * radii**3)) / (area * thickness)


def lattice_fluid_fraction(
    density_before: np.ndarray, density_after: np.ndarray, solid_fraction: np.ndarray
) -> float:
    """Fraction of the lattice volume whose fluid is compressed with the pore fluid.

    Parameters
    ----------
    density_before, density_after : (nz, ny, nx) lattice densities inside the platens at
        the start and at the steady end of an undrained isotropic increment.
    solid_fraction : (nz, ny, nx) particle covering fraction of each cell.

    The pore fluid's density change is the mean change over the cells no particle covers;
    every cell whose density changed as much counts fully. Result:
    ``sum(d rho) / (N_cells * mean d rho of the pore cells)``; 1 means the lattice
    compresses the fluid inside particles as much as the pore fluid.
    """
    change = density_after - density_before
    pores = solid_fraction <= 0.0
    if not np.any(pores):
        raise ValueError("no uncovered cell inside the platens to measure the pore fluid in")
    pore_change = float(np.mean(change[pores]))
    if pore_change == 0.0:
        raise ValueError("the pore fluid density did not change; no increment was applied")
    return float(np.sum(change) / (change.size * pore_change))
