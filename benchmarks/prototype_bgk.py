"""Prototype (benchmark only, not used by the solver): a BGK row kernel that numba vectorises.

Same contract as :func:`lbm.kernels.bgk.bgk_step` (shifted populations ``f[q, z, y, x]``,
fp64 arithmetic, periodic, per-plane ``stats`` = min rho, max u.u, NaN-propagating sum), written
to show what stops LLVM's loop vectoriser in the current row kernels and how to avoid it:

1. ``error_model="numpy"``: with numba's default ``"python"`` model, ``1.0 / rho`` carries a
   ZeroDivisionError branch, and LLVM reports "loop not vectorized: early exit loop".
2. One underlying array per stream of stores, or stores at a *compile-time* distance: rows of a
   2-D scratch array (``mom[0]``, ``mom[1]``, ``out[q, z, y]``, ``out[o, z, y]``) are the same
   object at a run-time stride, so LLVM reports "unsafe dependent memory operations" and gives
   up. Here the collided row goes to a flat buffer at the constant row stride :data:`S`, then
   one plain copy loop per direction writes ``g``.
3. No negative-index wrap-around in the hot loop: indices are cast to ``uint64`` (numba only
   wraps signed indices), otherwise the loads become ``vgatherqpd`` / ``vscatterqpd``.
4. No gather copy of the pulled populations: they are read straight from ``f`` at 15 per-row
   offsets; only the two end cells of a row (whose x neighbour wraps) take a second pass.
5. ``S`` is not a multiple of 4 KiB / 8: 15 rows 8 KiB apart alias in the L1 sets (measured
   9.9 -> 4.2 ns/cell for the collide loop when going from 1024 to 1032).

Run ``python -m benchmarks.prototype_bgk [N]`` to compare it with ``lbm.kernels.bgk.bgk_step``
in one process (same grid, same threads, interleaved repetitions).
"""

from __future__ import annotations

import sys
import time

import numpy as np
from numba import njit, prange, uint64

from lbm.kernels import FASTMATH
from lbm.lattice import E, W

S = 1032  # row stride of the flat row buffer (compile-time constant); rows need nx <= S
W0, W1, W7 = float(W[0]), float(W[1]), float(W[7])
EX, EY, EZ = E[:, 0].copy(), E[:, 1].copy(), E[:, 2].copy()
OPT = {"fastmath": FASTMATH, "error_model": "numpy"}
RHO_ROW, U2_ROW = 15, 16  # extra rows of the buffer: rho and u.u for the statistics


@njit(inline="always", **OPT)
def _bgk15(f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11, f12, f13, f14, omega):
    """BGK (Eq. 13) of one cell from its 15 pulled shifted populations; returns 15 + (rho, u.u)."""
    drho = f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8 + f9 + f10 + f11 + f12 + f13 + f14
    jx = (f1 - f2) + (f7 + f8 + f9 + f10 - f11 - f12 - f13 - f14)
    jy = (f3 - f4) + (f7 + f8 - f9 - f10 + f11 + f12 - f13 - f14)
    jz = (f5 - f6) + (f7 - f8 + f9 - f10 + f11 - f12 + f13 - f14)
    rho = 1.0 + drho
    inv = 1.0 / rho
    ux, uy, uz = jx * inv, jy * inv, jz * inv
    u2 = ux * ux + uy * uy + uz * uz
    base = drho - 1.5 * rho * u2
    g0 = f0 + omega * (W0 * base - f0)
    e, o = W1 * (base + 4.5 * rho * ux * ux), W1 * 3.0 * rho * ux
    g1, g2 = f1 + omega * (e + o - f1), f2 + omega * (e - o - f2)
    e, o = W1 * (base + 4.5 * rho * uy * uy), W1 * 3.0 * rho * uy
    g3, g4 = f3 + omega * (e + o - f3), f4 + omega * (e - o - f4)
    e, o = W1 * (base + 4.5 * rho * uz * uz), W1 * 3.0 * rho * uz
    g5, g6 = f5 + omega * (e + o - f5), f6 + omega * (e - o - f6)
    u = ux + uy + uz
    e, o = W7 * (base + 4.5 * rho * u * u), W7 * 3.0 * rho * u
    g7, g14 = f7 + omega * (e + o - f7), f14 + omega * (e - o - f14)
    u = ux + uy - uz
    e, o = W7 * (base + 4.5 * rho * u * u), W7 * 3.0 * rho * u
    g8, g13 = f8 + omega * (e + o - f8), f13 + omega * (e - o - f13)
    u = ux - uy + uz
    e, o = W7 * (base + 4.5 * rho * u * u), W7 * 3.0 * rho * u
    g9, g12 = f9 + omega * (e + o - f9), f12 + omega * (e - o - f12)
    u = ux - uy - uz
    e, o = W7 * (base + 4.5 * rho * u * u), W7 * 3.0 * rho * u
    g10, g11 = f10 + omega * (e + o - f10), f11 + omega * (e - o - f11)
    return (g0, g1, g2, g3, g4, g5, g6, g7, g8, g9, g10, g11, g12, g13, g14, rho, u2)


@njit(**OPT)
def collide_row(ff, offs, x0, x1, ob, omega):
    """Cells ``x0 <= x < x1`` (x0 >= 0): pulled ``f_q = ff[offs[q] + x]``; writes ``ob[r*S + x]``.

    ``ff`` is the flattened population array, ``offs`` (15,) int64 the per-direction offsets of
    this row, ``ob`` the flat (17 * S) float64 row buffer (15 populations, rho, u.u).
    """
    o0, o1, o2, o3, o4 = offs[0], offs[1], offs[2], offs[3], offs[4]
    o5, o6, o7, o8, o9 = offs[5], offs[6], offs[7], offs[8], offs[9]
    o10, o11, o12, o13, o14 = offs[10], offs[11], offs[12], offs[13], offs[14]
    for x in range(x0, x1):
        r = _bgk15(np.float64(ff[uint64(o0 + x)]), np.float64(ff[uint64(o1 + x)]),
                   np.float64(ff[uint64(o2 + x)]), np.float64(ff[uint64(o3 + x)]),
                   np.float64(ff[uint64(o4 + x)]), np.float64(ff[uint64(o5 + x)]),
                   np.float64(ff[uint64(o6 + x)]), np.float64(ff[uint64(o7 + x)]),
                   np.float64(ff[uint64(o8 + x)]), np.float64(ff[uint64(o9 + x)]),
                   np.float64(ff[uint64(o10 + x)]), np.float64(ff[uint64(o11 + x)]),
                   np.float64(ff[uint64(o12 + x)]), np.float64(ff[uint64(o13 + x)]),
                   np.float64(ff[uint64(o14 + x)]), omega)
        ob[uint64(x)] = r[0]
        ob[uint64(S + x)] = r[1]
        ob[uint64(2 * S + x)] = r[2]
        ob[uint64(3 * S + x)] = r[3]
        ob[uint64(4 * S + x)] = r[4]
        ob[uint64(5 * S + x)] = r[5]
        ob[uint64(6 * S + x)] = r[6]
        ob[uint64(7 * S + x)] = r[7]
        ob[uint64(8 * S + x)] = r[8]
        ob[uint64(9 * S + x)] = r[9]
        ob[uint64(10 * S + x)] = r[10]
        ob[uint64(11 * S + x)] = r[11]
        ob[uint64(12 * S + x)] = r[12]
        ob[uint64(13 * S + x)] = r[13]
        ob[uint64(14 * S + x)] = r[14]
        ob[uint64(RHO_ROW * S + x)] = r[15]
        ob[uint64(U2_ROW * S + x)] = r[16]


@njit(**OPT)
def store_row(ob, gg, base, nx, st):
    """``gg[base[q] + x] = ob[q*S + x]`` (one copy loop per direction) and fold the statistics."""
    for q in range(15):
        b = base[q]
        o = q * S
        for x in range(nx):
            gg[uint64(b + x)] = ob[uint64(o + x)]
    rmin, u2max, rsum = st[0], st[1], 0.0
    for x in range(nx):
        rho = ob[uint64(RHO_ROW * S + x)]
        u2 = ob[uint64(U2_ROW * S + x)]
        rmin = min(rmin, rho)
        u2max = max(u2max, u2)
        rsum += rho - 1.0 + u2
    st[0], st[1] = rmin, u2max
    st[2] += rsum


@njit(parallel=True, cache=True, **OPT)
def bgk_step(f, g, omega, stats):
    """Drop-in for :func:`lbm.kernels.bgk.bgk_step` (same arguments and results), ``nx <= S``."""
    nz, ny, nx = f.shape[1], f.shape[2], f.shape[3]
    if nx > S:
        raise ValueError("prototype bgk_step: nx exceeds the row-buffer stride S = 1032")
    ff = f.reshape(-1)
    gg = g.reshape(-1)
    plane = ny * nx
    vol = nz * plane
    for z in prange(nz):
        ob = np.empty(17 * S)
        offs = np.empty(15, np.int64)
        wrap = np.empty(15, np.int64)
        base = np.empty(15, np.int64)
        st = stats[z]
        st[0], st[1], st[2] = np.inf, 0.0, 0.0
        for y in range(ny):
            for q in range(15):
                zs = (z - EZ[q]) % nz
                ys = (y - EY[q]) % ny
                wrap[q] = q * vol + zs * plane + ys * nx
                offs[q] = wrap[q] - EX[q]
                base[q] = q * vol + z * plane + y * nx
            collide_row(ff, offs, 1, nx - 1, ob, omega)
            for x in (0, nx - 1):  # the two end cells: the pulled x index wraps
                for q in range(15):
                    offs[q] = wrap[q] + (x - EX[q]) % nx - x
                collide_row(ff, offs, x, x + 1, ob, omega)
            store_row(ob, gg, base, nx, st)


def compare(n: int = 160, repetitions: int = 4) -> dict:
    """MLUPS of this prototype and of ``lbm.kernels.bgk.bgk_step`` on an n^3 grid, one process.

    Checks first that both give the same populations and statistics (to 1e-12 in fp64).
    """
    import inspect

    from lbm.kernels.bgk import bgk_step as lbm_bgk_step

    if len(inspect.signature(lbm_bgk_step.py_func).parameters) == 5:  # (f, g, omega, omega_m, st)
        def reference(f, g, omega, stats):
            lbm_bgk_step(f, g, omega, omega, stats)  # omega_m = omega: plain BGK
    else:
        reference = lbm_bgk_step
    out = {}
    for prec, dtype in (("fp64", np.float64), ("fp32", np.float32)):
        rng = np.random.default_rng(0)
        f = (1e-3 * rng.standard_normal((15, n, n, n))).astype(dtype)
        g1, g2 = np.zeros_like(f), np.zeros_like(f)
        s1, s2 = np.zeros((n, 3)), np.zeros((n, 3))
        reference(f, g1, 1.25, s1)
        bgk_step(f, g2, 1.25, s2)
        tol = 1e-12 if dtype == np.float64 else 1e-6
        if not (np.allclose(g1, g2, atol=tol, rtol=0) and np.allclose(s1, s2, rtol=1e-9)):
            raise AssertionError(f"prototype differs from lbm.kernels.bgk.bgk_step ({prec})")
        best = {"lbm": np.inf, "prototype": np.inf}
        for _ in range(repetitions):
            for name, kernel in (("lbm", reference), ("prototype", bgk_step)):
                t0 = time.perf_counter()
                kernel(f, g1, 1.25, s1)
                best[name] = min(best[name], time.perf_counter() - t0)
        out[prec] = {k: n**3 / v / 1e6 for k, v in best.items()}
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(compare(int(sys.argv[1]) if len(sys.argv) > 1 else 160), indent=2))
