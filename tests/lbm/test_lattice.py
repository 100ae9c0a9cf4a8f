"""Isotropy identities of the D3Q15 set (validation.md, 'Lattice and units')."""

import math

import numpy as np

from lbm.lattice import CS2, OPP, W_FP32, E, Q, W


def test_d3q15_has_fifteen_distinct_velocities():
    assert Q == 15
    assert len({tuple(e) for e in E}) == 15
    assert np.count_nonzero((E**2).sum(1) == 1) == 6
    assert np.count_nonzero((E**2).sum(1) == 3) == 8


def test_weights_sum_to_one_and_match_eq16():
    # exact rationals 2/9, 1/9, 1/72: round-off only
    assert abs(W.sum() - 1.0) < 1e-15
    assert W[0] == 2.0 / 9.0 and np.all(W[1:7] == 1.0 / 9.0) and np.all(W[7:] == 1.0 / 72.0)


def test_float32_weights_sum_to_exactly_one_and_are_the_weights_to_a_float32_step():
    # exact sum of the float32 values (each is exact in float64): the fp32 collision then
    # keeps the mass (tests/lbm/test_collision.py); the nearest float32 weights sum to
    # 1 + 7.45e-9
    assert W_FP32.dtype == np.float32
    assert math.fsum(float(w) for w in W_FP32) == 1.0
    assert math.fsum(float(np.float32(w)) for w in W) != 1.0
    np.testing.assert_allclose(W_FP32, W, rtol=2.0**-23)
    assert W_FP32[0] == np.float32(2.0 / 9.0)
    assert np.all(W_FP32[1:7] == W_FP32[1]) and np.all(W_FP32[7:] == W_FP32[7])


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
