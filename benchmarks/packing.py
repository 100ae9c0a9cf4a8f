"""Sphere packings for the benchmarks, in lattice units (cells) and converted to SI by the caller.

* :func:`fcc_bed`  a periodic face-centred-cubic bed of equal spheres filling a chosen volume
  fraction (default 0.70, a dense granular bed; FCC touching spheres would fill 0.7405).
* :func:`paper_monolayer`  the paper's mapping case: ``n`` spheres with diameters uniform in
  [d_min, d_max] (um) on an 825 x 825 x 16 lattice with dx = 0.123 um, centred in the slab on a
  jittered square grid (neighbours may overlap: the case measures mapping cost, not physics).
"""

from __future__ import annotations

import numpy as np

FCC_BASIS = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])


def fcc_bed(shape: tuple[int, int, int], diameter_cells: float = 8.7, fraction: float = 0.70):
    """Periodic FCC packing of equal spheres in a box of ``shape`` cells.

    The FCC cube edge ``a`` is chosen so that an integer number of cubes fits each axis with
    ``a`` close to the edge of touching spheres of ``diameter_cells``; the radius is then set so the
    spheres fill ``fraction`` of the box (must be < 0.7405, so they never overlap).

    Returns
    -------
    centres : (N, 3) float64, cells, cell-centre coordinates in [0, shape)
    radius : float, cells
    """
    if not 0.0 < fraction < 0.74:
        raise ValueError(f"fraction={fraction}: FCC spheres without overlap fill at most 0.7405")
    a_touch = diameter_cells * np.sqrt(2.0)
    counts = [max(1, int(round(n / a_touch))) for n in shape]
    a = np.array(shape, dtype=np.float64) / counts
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij"), -1).reshape(-1, 3)
    centres = ((grid[:, None, :] + FCC_BASIS[None, :, :]) * a).reshape(-1, 3) + 0.25 * a
    volume = float(np.prod(shape))
    radius = (3.0 * fraction * volume / (4.0 * np.pi * len(centres))) ** (1.0 / 3.0)
    if 2.0 * radius > a.min() / np.sqrt(2.0):
        raise ValueError(f"shape={shape}: FCC cubes too anisotropic for fraction={fraction}")
    return centres, float(radius)


def paper_monolayer(n: int = 10_000, shape=(825, 825, 16), dx_um: float = 0.123,
                    d_min_um: float = 0.71, d_max_um: float = 1.42, seed: int = 0):
    """Paper-like sphere layer for the mapping benchmark.

    Returns
    -------
    centres_cells : (n, 3) float64, cells
    radii_cells : (n,) float64, cells (diameters uniform in [d_min_um, d_max_um] / dx_um)
    """
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    spacing = np.array(shape[:2], dtype=np.float64) / side
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)
    ij = ij[:n]
    xy = (ij + 0.5 + rng.uniform(-0.2, 0.2, size=(n, 2))) * spacing
    z = np.full((n, 1), shape[2] / 2.0)
    radii = 0.5 * rng.uniform(d_min_um, d_max_um, size=n) / dx_um
    return np.hstack([xy, z]), radii


def solid_indicator(shape: tuple[int, int, int], centres: np.ndarray, radius: float) -> np.ndarray:
    """1.0 where a cell centre (i, j, k) lies inside a sphere (periodic), else 0.0.

    Returns an array indexed ``[x, y, z]`` of ``shape``; used to give the peer's PSM kernel a
    realistic solid-fraction field (its branch-free kernel runs at the same speed for any values).
    """
    out = np.zeros(shape, dtype=np.float64)
    r = int(np.ceil(radius))
    offsets = np.arange(-r, r + 1)
    dx, dy, dz = np.meshgrid(offsets, offsets, offsets, indexing="ij")
    for c in centres:
        base = np.floor(c).astype(np.int64)
        ix, iy, iz = base[0] + dx, base[1] + dy, base[2] + dz
        inside = (ix - c[0]) ** 2 + (iy - c[1]) ** 2 + (iz - c[2]) ** 2 <= radius * radius
        out[ix[inside] % shape[0], iy[inside] % shape[1], iz[inside] % shape[2]] = 1.0
    return out
