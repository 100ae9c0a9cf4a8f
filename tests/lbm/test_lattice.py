"""Isotropy identities of the D3Q15 set (validation.md, 'Lattice and units')."""

import numpy as np

from lbm.lattice import CS2, OPP, E, Q, W


def test_d3q15_has_fifteen_distinct_velocities():
    assert Q == 15
    assert len({tuple(e) for e in E}) == 15
    assert np.count_nonzero((E**2).sum(1) == 1) == 6
    assert np.count_nonzero((E**2).sum(1) == 3) == 8


def test_weights_sum_to_one_and_match_eq16():
    # exact rationals 2/9, 1/9, 1/72: round-off only
    assert abs(W.sum() - 1.0) < 1e-15
    assert W[0] == 2.0 / 9.0 and np.all(W[1:7] == 1.0 / 9.0) and np.all(W[7:] == 1.0 / 72.0)


def test_first_moment_of_weights_vanishes():
    np.testing.assert_allclose(W @ E, 0.0, atol=1e-16)


def test_second_moment_is_isotropic_cs2():
    second = np.einsum("i,ia,ib->ab", W, E, E)
    np.testing.assert_allclose(second, CS2 * np.eye(3), atol=1e-15)


def test_third_moment_vanishes_and_fourth_is_isotropic():
    third = np.einsum("i,ia,ib,ic->abc", W, E, E, E)
    np.testing.assert_allclose(third, 0.0, atol=1e-16)
    fourth = np.einsum("i,ia,ib,ic,id->abcd", W, E, E, E, E)
    d = np.eye(3)
    iso = CS2**2 * (np.einsum("ab,cd->abcd", d, d) + np.einsum("ac,bd->abcd", d, d)
                    + np.einsum("ad,bc->abcd", d, d))
    np.testing.assert_allclose(fourth, iso, atol=1e-15)


def test_every_velocity_has_its_opposite():
    np.testing.assert_array_equal(E[OPP], -E)
    np.testing.assert_array_equal(OPP[OPP], np.arange(Q))
