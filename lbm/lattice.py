"""D3Q15 velocity set (paper Eq. 16; Qian, d'Humieres & Lallemand, EPL 17, 1992).

Everything here is derived, not typed by hand: the velocities are generated as the
rest vector, the 6 axis vectors and the 8 cube diagonals; the weights follow from the
speed class (|e|^2 = 0, 1, 3); the opposite of each direction is found by search.

Ordering (used everywhere in :mod:`lbm`):

* ``0``: rest, weight 2/9
* ``1..6``: +x, -x, +y, -y, +z, -z, weight 1/9
* ``7..14``: the diagonals (+-1, +-1, +-1), weight 1/72

Module constants
----------------
Q : int
    Number of velocities (15).
E : ndarray, shape (Q, 3), int64
    Lattice velocities ``e_i`` in lattice units (columns x, y, z).
W : ndarray, shape (Q,), float64
    Weights ``w_i`` of Eq. (16).
W_FP32 : ndarray, shape (Q,), float32
    The weights of the float32 kernels, summing to exactly 1 (:func:`float32_weights`).
OPP : ndarray, shape (Q,), int64
    ``OPP[i]`` is the index of ``-e_i``.
CS2 : float
    Lattice speed of sound squared, ``c_s^2 = 1/3``.
"""

import itertools
import math

import numpy as np

CS2 = 1.0 / 3.0

_WEIGHT_BY_SPEED2 = {0: 2.0 / 9.0, 1: 1.0 / 9.0, 3: 1.0 / 72.0}


def generate_velocities():
    """Return the D3Q15 velocities, shape (15, 3), int64, in the module's ordering."""
    rest = [(0, 0, 0)]
    axis = []
    for a in range(3):
        for sign in (1, -1):
            e = [0, 0, 0]
            e[a] = sign
            axis.append(tuple(e))
    diagonals = [tuple(-s for s in signs) for signs in itertools.product((-1, 1), repeat=3)]
    return np.array(rest + axis + diagonals, dtype=np.int64)


def weights_for(velocities):
    """Weights of Eq. (16) from the squared speed of each velocity, shape (Q,)."""
    speed2 = (velocities**2).sum(axis=1)
    return np.array([_WEIGHT_BY_SPEED2[int(s)] for s in speed2], dtype=np.float64)


def opposites_for(velocities):
    """Index of ``-e_i`` for every ``e_i``; raises ValueError if a velocity has no opposite."""
    opp = np.empty(len(velocities), dtype=np.int64)
    for i, e in enumerate(velocities):
        match = np.flatnonzero((velocities == -e).all(axis=1))
        if match.size != 1:
            raise ValueError(f"velocity {tuple(e)} has no unique opposite in the set")
        opp[i] = match[0]
    return opp


def float32_weights(weights):
    """``weights`` in float32 with a sum of exactly 1.

    A collision conserves the mass of a cell only as far as its weights sum to 1: the
    equilibria carry ``sum_i w_i drho``. Rounded to the nearest float32, the D3Q15 weights
    sum to 1 + 7.45e-9, so every fp32 step made ``7.45e-9 omega drho`` of mass per cell: a
    drift of the undrained constraint with the sign of the pore pressure (2.7e-9 of the
    fluid mass in 3000 steps of a closed box at drho = 1e-4). Here each moving weight is
    moved by at most one float32 step from the nearest so that the rest weight, ``1`` minus
    the others, is a float32 itself (nearest to its exact value); the sum is then 1 exactly.
    """
    exact = np.asarray(weights, dtype=np.float64)
    rest = np.flatnonzero(exact == exact.max())
    if rest.size != 1:
        raise ValueError("expected one largest (rest) weight")
    rest = int(rest[0])
    classes = sorted({float(w) for i, w in enumerate(exact) if i != rest})
    best = None
    for shifts in itertools.product((-1, 0, 1), repeat=len(classes)):
        w32 = exact.astype(np.float32)
        for value, shift in zip(classes, shifts, strict=True):
            wk = np.float32(value)
            for _ in range(abs(shift)):
                wk = np.nextafter(wk, np.float32(np.sign(shift) * np.inf))
            w32[exact == value] = wk
        w_rest = 1.0 - math.fsum(float(w) for i, w in enumerate(w32) if i != rest)
        if float(np.float32(w_rest)) != w_rest:
            continue
        w32[rest] = w_rest
        error = float(np.max(np.abs(w32.astype(np.float64) - exact) / exact))
        if best is None or error < best[0]:
            best = (error, w32)
    if best is None:
        raise ValueError("no float32 weights within one step of the nearest sum to 1")
    return best[1]


E = generate_velocities()
Q = len(E)
W = weights_for(E)
W_FP32 = float32_weights(W)
OPP = opposites_for(E)

for _arr in (E, W, W_FP32, OPP):
    _arr.setflags(write=False)
