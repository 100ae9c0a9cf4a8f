"""Figures of the coupled tests: Fig. 4 (B-value test) and Fig. 10 (pore pressure).

Drawn from the result files only (``demlbm plot`` redraws them); matplotlib's Agg
backend, PNG next to the result file.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_bvalue(path: Path) -> list[Path]:
    """Fig. 4: (a) mean fluid stress on the platens against time for every beta;
    (b) B against beta, measured and from Skempton's theory with both fluid fractions."""
    path = Path(path)
    rows = []
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4.2))
    with h5py.File(path, "r") as h5:
        for name in sorted(h5, key=lambda k: h5[k].attrs["beta"]):
            g = h5[name]
            rows.append(dict(g.attrs))
            ax_a.plot(np.asarray(g["time"]) * 1e6, g["wall_fluid_stress"],
                      label=f"beta = {g.attrs['beta']:.3g} 1/Pa")
    ax_a.set_xlabel("time (us)")
    ax_a.set_ylabel("mean fluid stress on platens (Pa)")
    ax_a.set_title("(a) fluid stress on the confining platens")
    ax_a.legend(fontsize=8)
    beta = np.array([r["beta"] for r in rows])
    ax_b.semilogx(beta, [r["B"] for r in rows], "o-", label="DEM-LBM (measured)")
    ax_b.semilogx(beta, [r["B_theory_2d"] for r in rows], "s--",
                  label="Skempton, 2D porosity")
    ax_b.semilogx(beta, [r["B_theory_lattice"] for r in rows], "^--",
                  label="Skempton, lattice fluid fraction")
    ax_b.set_xlabel("LBM fluid compressibility beta (1/Pa)")
    ax_b.set_ylabel("B")
    ax_b.set_title("(b) B-value against compressibility")
    ax_b.legend(fontsize=8)
    fig.tight_layout()
    out = path.with_name(path.stem + "_fig4.png")
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_pore_pressure(paths: list[Path], out: Path) -> Path:
    """Fig. 10: mean pore pressure against axial strain for coupled result files."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for path in paths:
        with h5py.File(path, "r") as h5:
            ts = h5["timeseries"]
            beta = h5["summary"].attrs.get("beta", np.nan)
            ax.plot(100 * np.asarray(ts["axial_strain"]), ts["pore_pressure"],
                    label=f"beta = {beta:.3g} 1/Pa")
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("mean pore pressure (Pa)")
    ax.set_title("Pore pressure (Fig. 10)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
