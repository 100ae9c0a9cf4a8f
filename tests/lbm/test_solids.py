"""Sphere mapping: exact inside/outside cells, volume, smoothness, slots."""

import numba
import numpy as np
import pytest

from lbm.solids import (
    _map_row_blocks,
    cell_fraction,
    cube_fraction_below_plane,
    map_spheres,
    numbered_as_given,
    row_order,
)


def _map(centres, radii, shape=(24, 24, 24), periodic=(True, True, True)):
    nz, ny, nx = shape
    eps = np.zeros((2, nz, ny, nx), np.float32)
    ids = np.zeros((2, nz, ny, nx), np.int32)
    map_spheres(np.asarray(centres, float), np.asarray(radii, float), np.array(periodic),
                eps, ids)
    return eps, ids


def test_cube_plane_fraction_is_exact_for_axis_and_diagonal_planes():
    assert cube_fraction_below_plane(1.0, 0.0, 0.0, 0.0) == pytest.approx(0.5, abs=1e-6)
    assert cube_fraction_below_plane(1.0, 0.0, 0.0, 0.25) == pytest.approx(0.75, abs=1e-6)
    n = 1 / np.sqrt(3.0)
    # plane through the cube centre normal to the diagonal halves the cube
    assert cube_fraction_below_plane(n, n, n, 0.0) == pytest.approx(0.5, abs=1e-12)
    assert cube_fraction_below_plane(n, n, n, 0.9) == 1.0
    assert cube_fraction_below_plane(n, n, n, -0.9) == 0.0


def test_cells_fully_inside_or_outside_are_exactly_one_or_zero():
    assert cell_fraction(0.3, 0.2, 0.1, 3.0) == 1.0
    assert cell_fraction(4.0, 0.0, 0.0, 3.0) == 0.0


@pytest.mark.parametrize("radius", [0.6, 1.3, 3.0, 5.7])
def test_mapping_gives_each_cell_the_fraction_of_cell_fraction(radius):
    # map_spheres skips the formula on the cells surely inside and evaluates it branch-free
    # in chunks; every cell must still get cell_fraction's value (float32 storage: 1e-6),
    # the cells inside exactly 1, including centres on cell centres and faces
    rng = np.random.default_rng(5)
    centres = [rng.random(3) * 2 + 11, np.array([12.0, 12.0, 12.0]), np.array([12.5, 11.0, 12.5])]
    for centre in centres:
        eps, ids = _map([centre], [radius])
        reach = int(radius + 2)
        lo = np.floor(centre).astype(int) - reach
        expected = np.zeros_like(eps[0])
        for z in range(lo[2], lo[2] + 2 * reach + 2):
            for y in range(lo[1], lo[1] + 2 * reach + 2):
                for x in range(lo[0], lo[0] + 2 * reach + 2):
                    expected[z, y, x] = cell_fraction(x - centre[0], y - centre[1],
                                                      z - centre[2], radius)
        assert np.abs(eps[0] - expected).max() < 1e-6
        assert np.array_equal(eps[0] == 1.0, expected == 1.0)
        assert np.array_equal(ids[0] == 0, expected > 0)
        assert not eps[1].any()


@pytest.mark.parametrize("radius", [3.0, 6.0])
def test_mapped_volume_within_1_percent_of_sphere_at_6_and_12_cells_per_diameter(radius):
    # requirement: 1% at 6 cells per diameter; measured max ~0.1% (R=3) over 10 offsets
    rng = np.random.default_rng(2)
    for _ in range(10):
        eps, _ = _map([12.0 + rng.random(3)], [radius])
        vol = eps.astype(np.float64).sum()
        assert abs(vol / (4 / 3 * np.pi * radius**3) - 1) < 0.01


def test_mapped_volume_is_smooth_in_position():
    # moving by 0.1 cell must change the volume by < 0.1% (measured ~0.04% at R = 3)
    vols = []
    for s in np.arange(0.0, 1.01, 0.1):
        eps, _ = _map([[11.0 + s, 11.3, 11.7]], [3.0])
        vols.append(eps.astype(np.float64).sum())
    assert np.abs(np.diff(vols)).max() / vols[0] < 1e-3


def test_overlapping_spheres_fill_two_slots_and_renormalise():
    eps, ids = _map([[10.0, 12.0, 12.0], [13.0, 12.0, 12.0]], [3.0, 3.0])
    total = eps.astype(np.float64).sum(axis=0)
    assert total.max() <= 1.0 + 1e-6
    both = (eps[0] > 0) & (eps[1] > 0)
    assert both.any()
    assert set(np.unique(ids[0][eps[0] > 0])) == {0, 1}


def test_sphere_wraps_across_periodic_boundary_and_is_clipped_otherwise():
    vol = 4 / 3 * np.pi * 27
    eps, _ = _map([[0.2, 12.0, 23.9]], [3.0])
    assert abs(eps.astype(np.float64).sum() / vol - 1) < 0.01
    eps, _ = _map([[-0.5, 12.0, 12.0]], [3.0], periodic=(False, True, True))
    assert 0.3 < eps.astype(np.float64).sum() / vol < 0.7


@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, False)])
def test_mapping_is_the_same_for_any_split_into_row_blocks_and_any_thread_count(periodic):
    # overlapping spheres across the periodic faces: the blocks' rows wrap and meet two slots
    rng = np.random.default_rng(3)
    centres = rng.random((50, 3)) * [30.0, 37.0, 11.0] - [2.0, 2.0, 1.0]
    radii = 1.0 + 4.0 * rng.random(50)
    args = (centres, radii, np.array(periodic))
    whole = np.zeros((2, 11, 37, 30), np.float32), np.zeros((2, 11, 37, 30), np.int32)
    _map_row_blocks(*args, *whole, 1)
    assert (whole[0][1] > 0).any()
    for blocks in (2, 5, 37):
        split = np.full_like(whole[0], 9.0), np.full_like(whole[1], 9)
        _map_row_blocks(*args, *split, blocks)
        np.testing.assert_array_equal(split[0], whole[0])
        np.testing.assert_array_equal(split[1], whole[1])
    threads = numba.get_num_threads()
    try:
        for n in {1, threads}:
            numba.set_num_threads(n)
            eps, ids = _map(centres, radii, shape=(11, 37, 30), periodic=periodic)
            np.testing.assert_array_equal(eps, whole[0])
            np.testing.assert_array_equal(ids, whole[1])
    finally:
        numba.set_num_threads(threads)


def test_row_order_goes_plane_by_plane_then_row_by_row_whatever_the_given_order():
    # cells (x, y, z): (5, 1, 0), (1, 0, 1), (0, 1, 0), (3, 1, 0), and (3, 1, 0) again
    centres = np.array([[5.2, 1.0, 0.1], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0], [3.1, 1.2, 0.4],
                        [2.9, 1.0, 0.2]])
    assert row_order(centres).tolist() == [2, 4, 3, 0, 1]  # one cell: by exact z
    shuffled = centres[[3, 0, 4, 1, 2]]
    np.testing.assert_array_equal(shuffled[row_order(shuffled)], centres[row_order(centres)])
    assert row_order(np.zeros((0, 3))).size == 0


def test_numbered_as_given_renumbers_particles_and_keeps_empty_cells():
    ids = np.array([[0, -1, 2], [1, 1, -1]], np.int32)
    out = numbered_as_given(ids, np.array([7, 3, 5]))
    assert out.dtype == np.int32 and out.tolist() == [[7, -1, 5], [3, 3, -1]]
    empty = np.full((2, 3), -1, np.int32)
    assert numbered_as_given(empty, np.zeros(0, np.int64)).tolist() == empty.tolist()
