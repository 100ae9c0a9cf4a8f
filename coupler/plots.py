"""Figures like the paper's Figs. 5-9, redrawn from a result HDF5 file (``output.py``).

* ``stress_path.png``      q vs p' (Eqs. 27-28), a marker every 0.5 % axial strain (Fig. 5a, 6)
* ``stress_ratio.png``     q/p' vs axial strain (Fig. 5b, 7)
* ``volumetric_strain.png`` volumetric vs axial strain (drained runs)
* ``velocity_<e>.png``     particle velocity vectors at the snapshot nearest 10 % strain,
                           over the local deviatoric strain rate (Fig. 8)
* ``velocity_fluctuations_<e>.png`` the same with the velocities less the least-squares
                           affine field (the non-affine part, where the bands stand out)
* ``particle_stress_<e>.png`` particle stresses (Eq. 9) at that snapshot with the shear-band
                           contour of the same strain-rate field (Fig. 9)
* :func:`plot_bvalue`: wall fluid stress vs time and B vs fluid compressibility (Fig. 4)

Shear bands are a computed field, :func:`coupler.stress.deviatoric_strain_rate_grid` (grid
of 2 mean diameters), outlined where it exceeds ``BAND_FACTOR`` times its median.  The
``draw_*`` functions take an Axes so that several runs (e.g. DEM-CV and DEM-LBM) can share
a figure.
"""

from __future__ import annotations

import glob
from functools import partial
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

from coupler.output import (  # noqa: E402
    Result,
    ResultFileError,
    bvalue_rows,
    read_result,
    result_kind,
)
from coupler.stress import deviatoric_strain_rate_grid  # noqa: E402

MARKER_STRAIN = 0.005
"""Axial-strain spacing of the stress-path markers (the paper's 0.5 %)."""
FIELD_STRAIN = 0.10
"""Snapshot strain of the velocity and particle-stress maps (the paper's 10 %)."""
BAND_FACTOR = 2.0
"""Shear-band outline: local deviatoric strain rate above this multiple of its median."""


def _markers(series: dict[str, np.ndarray]) -> np.ndarray:
    strain = series["axial_strain"]
    targets = np.arange(0.0, np.nanmax(strain) + 1e-12, MARKER_STRAIN)
    return np.unique(np.searchsorted(strain, targets).clip(0, len(strain) - 1))


def draw_stress_path(ax, result: Result, label: str = "") -> None:
    """q vs p' (Pa) with a marker every 0.5 % axial strain."""
    ts = result.timeseries
    ax.plot(ts["p"], ts["q"], "-", marker="o", markevery=list(_markers(ts)), ms=3,
            label=label or None)
    ax.set_xlabel("p' (Pa)")
    ax.set_ylabel("q (Pa)")


def draw_stress_ratio(ax, result: Result, label: str = "") -> None:
    """q/p' vs axial strain (%)."""
    ts = result.timeseries
    ax.plot(100 * ts["axial_strain"], ts["ratio"], label=label or None)
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("q / p'")


def draw_volumetric_strain(ax, result: Result, label: str = "") -> None:
    """Volumetric vs axial strain (%), compression positive."""
    ts = result.timeseries
    ax.plot(100 * ts["axial_strain"], 100 * ts["volumetric_strain"], label=label or None)
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("volumetric strain (%)")


def non_affine_velocities(positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """(N, 2) velocity fluctuations: particle velocity minus the least-squares affine field
    v = v0 + L (x - x_mean) (m/s)."""
    x = positions[:, :2] - positions[:, :2].mean(axis=0)
    design = np.hstack([np.ones((len(x), 1)), x])
    coef, *_ = np.linalg.lstsq(design, velocities[:, :2], rcond=None)
    return velocities[:, :2] - design @ coef


def _shear_field(snap: dict, bounds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cell = 4.0 * float(np.mean(snap["radii"]))
    return deviatoric_strain_rate_grid(snap["positions"], snap["velocities"], bounds, cell)


def _bounds(snap: dict) -> tuple[float, float, float, float]:
    pos, r = snap["positions"], snap["radii"]
    return (float(np.min(pos[:, 0] - r)), float(np.max(pos[:, 0] + r)),
            float(np.min(pos[:, 1] - r)), float(np.max(pos[:, 1] + r)))


def _band_contour(ax, xc, yc, rate, scale: float) -> None:
    level = BAND_FACTOR * float(np.median(rate))
    if np.max(rate) > level > 0:
        ax.contour(xc * scale, yc * scale, rate, levels=[level], colors="k", linewidths=1.2)


def draw_velocity_field(ax, snap: dict, non_affine: bool = False) -> None:
    """The particles' velocity vectors, as the paper's Fig. 8 draws them (``non_affine``:
    their departure from the least-squares affine field, :func:`non_affine_velocities`,
    where the bands stand out), over the deviatoric strain-rate field (1/s) and its band
    contour."""
    bounds = _bounds(snap)
    xc, yc, rate = _shear_field(snap, bounds)
    um = 1e6
    mesh = ax.pcolormesh(xc * um, yc * um, rate, shading="auto", cmap="Greys", alpha=0.6)
    plt.colorbar(mesh, ax=ax, label="deviatoric strain rate (1/s)")
    v = (non_affine_velocities(snap["positions"], snap["velocities"]) if non_affine
         else snap["velocities"][:, :2])
    ax.quiver(snap["positions"][:, 0] * um, snap["positions"][:, 1] * um, v[:, 0], v[:, 1],
              color="tab:blue", angles="xy", width=0.002)
    _band_contour(ax, xc, yc, rate, um)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")


def draw_particle_stress(ax, snap: dict) -> None:
    """Particles coloured by their mean stress (sigma_1 + sigma_2)/2 of Eq. (9), Fig. 9."""
    um = 1e6
    pos, r, s = snap["positions"], snap["radii"], snap["stress"]
    pressure = 0.5 * (s[:, 0, 0] + s[:, 1, 1])
    circles = EllipseCollection(2 * r * um, 2 * r * um, np.zeros_like(r), units="xy",
                                offsets=pos[:, :2] * um, offset_transform=ax.transData,
                                cmap="viridis")
    circles.set_array(pressure)
    ax.add_collection(circles)
    plt.colorbar(circles, ax=ax, label="particle stress (sigma_1+sigma_2)/2 (Pa)")
    xc, yc, rate = _shear_field(snap, _bounds(snap))
    _band_contour(ax, xc, yc, rate, um)
    x0, x1, y0, y1 = _bounds(snap)
    ax.set_xlim(x0 * um, x1 * um)
    ax.set_ylim(y0 * um, y1 * um)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_file(path) -> list[Path]:
    """The figures of a result file, chosen by its kind: a biaxial run's
    (:func:`plot_result`) or the B-value tests' (:func:`plot_bvalue`). ResultFileError
    for another file, or one that holds nothing to draw."""
    kind = result_kind(path)
    if kind not in ("biaxial", "bvalue"):
        raise ResultFileError(f"{path}: a {kind or 'non-demlbm'} file has no figures; give a "
                              "biaxial result (biaxial_*.h5) or the B-value file (bvalue.h5)")
    written = plot_result(path) if kind == "biaxial" else plot_bvalue(path)
    if not written:
        what = "fewer than two samples" if kind == "biaxial" else "no finished B-value test"
        raise ResultFileError(f"{path} holds nothing to draw yet ({what})")
    return written


def plot_result(path) -> list[Path]:
    """Draw this module's figures for one result file, next to it; return their paths. The
    field figures of other snapshot strains, left by an earlier run of the same name, are
    removed first."""
    path = Path(path)
    result = read_result(path)
    stem = path.with_suffix("")
    title = f"{result.attrs.get('kind', '')} {result.attrs.get('mode', '')}".strip()
    written = []
    if "p" in result.timeseries and len(result.timeseries["p"]) > 1:
        for name, draw in (("stress_path", draw_stress_path), ("stress_ratio", draw_stress_ratio)):
            fig, ax = plt.subplots(figsize=(5, 4))
            draw(ax, result)
            ax.set_title(title)
            written.append(_save(fig, Path(f"{stem}_{name}.png")))
        if result.attrs.get("mode") == "drained":
            fig, ax = plt.subplots(figsize=(5, 4))
            draw_volumetric_strain(ax, result)
            written.append(_save(fig, Path(f"{stem}_volumetric_strain.png")))
    fields = (("velocity", draw_velocity_field),
              ("velocity_fluctuations", partial(draw_velocity_field, non_affine=True)),
              ("particle_stress", draw_particle_stress))
    for name, _ in fields:
        for stale in path.parent.glob(f"{glob.escape(stem.name)}_{name}_*pct.png"):
            stale.unlink()
    moving = [s for s in result.snapshots if s["axial_strain"] > 0]
    if moving:
        snap = min(moving, key=lambda s: abs(s["axial_strain"] - FIELD_STRAIN))
        tag = f"{100 * snap['axial_strain']:.1f}pct"
        for name, draw in fields:
            fig, ax = plt.subplots(figsize=(6, 5))
            draw(ax, snap)
            ax.set_title(f"{title}, axial strain {100 * snap['axial_strain']:.1f} %")
            written.append(_save(fig, Path(f"{stem}_{name}_{tag}.png")))
    return written


def plot_bvalue(path) -> list[Path]:
    """Fig. 4 from a B-value result file (``coupler.bvalue``): (a) mean fluid stress on the
    platens vs time for every compressibility, (b) measured and Skempton B vs compressibility
    (none when the file holds no finished test)."""
    path = Path(path)
    with h5py.File(path, "r") as h5:
        histories = {name: (g["time"][...], g["wall_fluid_stress"][...])
                     for name, g in h5.items() if "time" in g}
    rows = bvalue_rows(path)
    if not rows:
        return []
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(10, 4))
    # groups are named beta_<beta> (coupler.bvalue): drawn and labelled in order of beta
    for name in sorted(histories, key=lambda n: float(n.removeprefix("beta_"))):
        t, stress = histories[name]
        ax_a.plot(1e3 * t, stress, label=f"beta = {name.removeprefix('beta_')} 1/Pa")
    ax_a.set_xlabel("time (ms)")
    ax_a.set_ylabel("mean fluid stress on platens (Pa)")
    if histories:
        ax_a.legend(fontsize=7)
    beta = [r["beta"] for r in rows]
    ax_b.semilogx(beta, [r["B"] for r in rows], "o-", label="DEM-LBM")
    for key, label in (("B_theory_2d", "Skempton, 2D porosity"),
                       ("B_theory_lattice", "Skempton, lattice fluid fraction")):
        if all(key in r for r in rows):
            ax_b.semilogx(beta, [r[key] for r in rows], "s--", label=label)
    ax_b.set_xlabel("fluid compressibility (1/Pa)")
    ax_b.set_ylabel("B")
    ax_b.legend(fontsize=7)
    return [_save(fig, path.with_name(path.stem + "_bvalue.png"))]
