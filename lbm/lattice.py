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
OPP : ndarray, shape (Q,), int64
    ``OPP[i]`` is the index of ``-e_i``.
CS2 : float
    Lattice speed of sound squared, ``c_s^2 = 1/3``.
"""

import itertools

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


E = generate_velocities()
Q = len(E)
W = weights_for(E)
OPP = opposites_for(E)

for _arr in (E, W, OPP):
    _arr.setflags(write=False)
