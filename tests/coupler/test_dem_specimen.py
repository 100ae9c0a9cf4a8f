"""Specimen geometry (pure): loose placement is overlap-free and reproducible, sizes stay in
range, and the 2D porosity is 1 - sum(pi r^2) / A."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coupler.config import ConfigError, config_from_dict
from coupler.specimen import (
    MIN_MESH_SPAN,
    area_porosity,
    check_walls,
    domain_for,
    loose_packing,
    min_gap,
)


def _spec(**changes):
    return config_from_dict({"specimen": {"n_particles": 200, **changes}}).specimen


def test_loose_packing_has_no_overlap_with_spheres_or_walls():
    packing = loose_packing(_spec(), seed=3)
    assert min_gap(packing) > 0.0


def test_loose_packing_is_reproducible_with_the_seed():
    a, b, c = (loose_packing(_spec(), seed) for seed in (5, 5, 6))
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.radii, b.radii)
    assert not np.array_equal(a.radii, c.radii)


@pytest.mark.parametrize("distribution", ["uniform_diameter", "uniform_volume"])
def test_diameters_stay_between_min_and_max(distribution):
    spec = _spec(distribution=distribution)
    d = 2 * loose_packing(spec, seed=1).radii
    assert d.min() >= spec.min_diameter and d.max() <= spec.max_diameter


def test_centres_lie_in_the_mid_plane_of_the_slab():
    packing = loose_packing(_spec(), seed=1)
    np.testing.assert_allclose(packing.positions[:, 2], packing.thickness / 2)
    assert packing.thickness > 2 * packing.radii.max()  # no contact with a periodic image


def test_area_porosity_of_four_discs_in_a_square():
    # four discs of radius 1 in a 4 x 4 square: porosity 1 - 4 pi / 16
    assert area_porosity(np.ones(4), 16.0) == pytest.approx(1 - np.pi / 4, rel=1e-14)


def test_domain_holds_platens_long_enough_for_liggghts_mesh_check():
    packing = loose_packing(_spec(n_particles=20), seed=1)
    domain = domain_for(packing)
    assert domain.platen_length >= MIN_MESH_SPAN
    assert domain.hi[0] - domain.lo[0] > domain.platen_length


def test_a_platen_pressed_into_the_spheres_as_a_loaded_contact_is_accepted():
    """The top platen lowered until the spheres under it overlap it by at most 0.3 of their
    radius (the demo specimen at 500 Pa with Table 1's stiffness: 0.31; 0.11 at 150 Pa,
    which the limit of 0.1 before refused) is a consolidated specimen, not a misplaced one."""
    packing = loose_packing(_spec(), seed=3)
    y, r = packing.positions[:, 1], packing.radii
    x0, x1, y0, _ = packing.walls
    pressed = dataclasses.replace(packing, walls=(x0, x1, y0, float(np.max(y + 0.7 * r))))
    check_walls(pressed, "specimen.h5")
    # 0.6 of a radius, past the limit of half a radius, is refused
    cut = dataclasses.replace(packing, walls=(x0, x1, y0, float(np.max(y + 0.4 * r))))
    with pytest.raises(ConfigError, match="overlaps a platen by 0.6 of its radius"):
        check_walls(cut, "specimen.h5")


@pytest.mark.parametrize(
    ("walls", "fragment"),
    [
        (lambda w: (w[1], w[0], w[2], w[3]), "platens overlap or are out of order"),
        (lambda w: (w[0], w[1], w[2], 0.5 * (w[2] + w[3])), "overlaps a platen"),
    ],
)
def test_specimen_walls_that_cross_or_cut_the_particles_are_rejected(walls, fragment):
    packing = loose_packing(_spec(), seed=3)
    check_walls(packing, "specimen.h5")  # the loose packing itself is accepted
    bad = dataclasses.replace(packing, walls=walls(packing.walls))
    with pytest.raises(ConfigError, match=fragment) as err:
        check_walls(bad, "specimen.h5")
    assert str(err.value).startswith("specimen.h5: ")
