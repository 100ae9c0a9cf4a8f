"""DEM-CV against DEM-LBM on the same specimen (paper Figs. 5-10), one command.

``run_comparison`` runs the DEM-CV reference and the undrained DEM-LBM test at each
compressibility (a result file already there is reused only when it is complete, was sheared
from the specimen now in the output directory, and with the configuration of now:
:func:`reusable`; an interrupted coupled run of the same settings is continued from its
checkpoint, :func:`coupler.undrained.continuable`), then draws side by side: the stress
paths with a marker every 0.5 % strain (Figs. 5a, 6), the stress ratio (Figs. 5b, 7),
the pore pressure (Fig. 10; with DEM-CV's equivalent pore pressure, :func:`cv_pore_pressure`,
which the paper does not draw), and, at the last snapshot, the particle velocities
(Fig. 8), their non-affine part and the particle stresses (Fig. 9) with the computed shear
bands.
It also reports the largest difference in q between DEM-LBM and DEM-CV below 4 %
strain, normalised by DEM-CV's q there (the comparison of the paper's Fig. 5).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from coupler.biaxial import run_biaxial
from coupler.config import Config
from coupler.fluid import fluid_units
from coupler.output import (
    COUPLED_SECTIONS,
    CV_SECTIONS,
    Result,
    read_result,
    run_record,
)
from coupler.plots import (
    draw_particle_stress,
    draw_stress_path,
    draw_stress_ratio,
    draw_velocity_field,
)
from coupler.prepare import load_specimen
from coupler.undrained import continuable, result_path, run_undrained_biaxial

SMALL_STRAIN = 0.04
"""Upper end of the small-strain range of Fig. 5, where DEM-LBM should follow DEM-CV."""


def q_difference(coupled: Result, cv: Result, upto: float = SMALL_STRAIN) -> float:
    """max |q_LBM - q_CV| / max |q_CV| over axial strains up to ``upto`` (q_CV interpolated
    at the coupled run's strains)."""
    e_c, q_c = coupled.timeseries["axial_strain"], coupled.timeseries["q"]
    e_r, q_r = cv.timeseries["axial_strain"], cv.timeseries["q"]
    keep = e_c <= min(upto, e_r.max())
    if not keep.any():
        return float("nan")
    reference = np.interp(e_c[keep], e_r, q_r)
    scale = np.max(np.abs(q_r[e_r <= upto])) if np.any(e_r <= upto) else np.nan
    return float(np.max(np.abs(q_c[keep] - reference)) / scale)


def cv_pore_pressure(cv: Result) -> np.ndarray:
    """DEM-CV's equivalent pore pressure, Pa: ``sigma_c - sigma'_xx``, the confining stress
    less the side platens' stress. In an undrained test at constant total confining stress
    the pore pressure is what the lateral effective stress has lost; a constant-volume
    test holds the volume instead, and this is the pore pressure that would have held it.
    It is a rise from the start: it compares with DEM-LBM's ``u - u0`` (``[coupling]
    initial_pore_pressure`` is ``u0``)."""
    return float(cv.attrs["confining_stress"]) - cv.timeseries["wall_sxx"]


def pore_pressure_rise(coupled: Result) -> np.ndarray:
    """DEM-LBM's mean pore pressure less its first sample, ``u - u0``, Pa (the first sample
    is taken before the first step, with the fluid still at ``u0``)."""
    u = coupled.timeseries["pore_pressure"]
    return u - u[0]


def run_comparison(config: Config, compressibilities=None) -> dict:
    """DEM-CV and DEM-LBM at each compressibility (default: ``[fluid]``'s), figures, summary."""
    start = time.perf_counter()
    betas = list(compressibilities or [fluid_units(config).beta])
    specimen = str(load_specimen(config)[2]["created"])  # or the error naming the fix
    cv_path = config.run.path / "biaxial_cv.h5"
    if not reusable(cv_path, specimen, config, CV_SECTIONS):
        run_biaxial(config, "cv")
    cv = read_result(cv_path)
    coupled = {}
    for beta in betas:
        path = result_path(config, beta)
        if not reusable(path, specimen, config, COUPLED_SECTIONS):
            # an interrupted run of these settings continues; anything else starts again
            resume = continuable(config, beta, specimen)
            run_undrained_biaxial(config, restart=resume, compressibility=beta,
                                  start_over=not resume)
        coupled[beta] = read_result(path)
    figures = draw_comparison(cv, coupled, config.run.path)
    rows = [{"beta": beta, "q_difference_below_4pct": q_difference(r, cv),
             "pore_pressure_final": float(r.timeseries["pore_pressure"][-1]),
             "pore_pressure_rise_final": float(pore_pressure_rise(r)[-1]),
             "axial_strain": float(r.timeseries["axial_strain"][-1])}
            for beta, r in coupled.items()]
    print(format_comparison(rows), file=sys.stderr)
    return {"mode": "compare", "cv": str(cv_path),
            "cv_pore_pressure_final": float(cv_pore_pressure(cv)[-1]), "results": rows,
            "figures": [str(f) for f in figures], "wall_clock_s": time.perf_counter() - start}


def reusable(path: Path, specimen_created: str, config: Config, sections) -> bool:
    """Whether the result file ``path`` can stand for a run of ``config`` now: it is complete
    (it holds its summary, which a run writes last), it was sheared from that specimen (its
    ``specimen_created`` is the specimen file's ``created``), and it ran with the same
    ``sections`` of the configuration (:func:`coupler.output.config_differences`: it may have
    run further and sampled elsewhere). A killed run, a re-prepared specimen or a changed
    rate, fluid or material is run again, not compared."""
    record = run_record(path)
    return (record is not None and record.finished
            and record.matches(specimen_created, config, sections))


def coupled_label(beta: float, result: Result) -> str:
    """The legend of a coupled run: its compressibility and, where the specimen's B-value
    test measured one (the summary's ``B``), Skempton's B, by which the paper labels its
    curves (Figs. 5-10)."""
    b = result.summary.get("B")
    measured = isinstance(b, (float, np.floating)) and np.isfinite(b)
    return f"DEM-LBM beta={beta:.3g}" + (f", B={b:.3f}" if measured else "")


def draw_comparison(cv: Result, coupled: dict, out_dir: Path) -> list[Path]:
    """The side-by-side figures; returns their paths."""
    out_dir = Path(out_dir)
    fig, (ax_path, ax_ratio, ax_u) = plt.subplots(1, 3, figsize=(15, 4.3))
    draw_stress_path(ax_path, cv, "DEM-CV")
    draw_stress_ratio(ax_ratio, cv, "DEM-CV")
    ax_u.plot(100 * cv.timeseries["axial_strain"], cv_pore_pressure(cv), "k--",
              label="DEM-CV equivalent, sigma_c - sigma'_xx")
    for beta, result in coupled.items():
        label = coupled_label(beta, result)
        draw_stress_path(ax_path, result, label)
        draw_stress_ratio(ax_ratio, result, label)
        ts = result.timeseries
        ax_u.plot(100 * ts["axial_strain"], pore_pressure_rise(result), label=label)
    ax_u.set_xlabel("axial strain (%)")
    ax_u.set_ylabel("mean pore pressure rise u - u0 (Pa)")
    ax_u.set_title("pore pressure (Fig. 10)")
    for ax in (ax_path, ax_ratio, ax_u):
        ax.legend(fontsize=7)
    fig.tight_layout()
    paths = [out_dir / "compare_stress_paths.png"]
    fig.savefig(paths[0], dpi=120)
    plt.close(fig)
    runs = {"DEM-CV": cv, **{coupled_label(b, r): r for b, r in coupled.items()}}
    snaps = {name: r.snapshots[-1] for name, r in runs.items() if r.snapshots}
    if snaps:
        fig, axes = plt.subplots(3, len(snaps), figsize=(5.5 * len(snaps), 15), squeeze=False)
        for k, (name, snap) in enumerate(snaps.items()):
            draw_velocity_field(axes[0, k], snap)
            draw_velocity_field(axes[1, k], snap, non_affine=True)
            draw_particle_stress(axes[2, k], snap)
            strain = 100 * float(snap.get("axial_strain", np.nan))
            axes[0, k].set_title(f"{name}\nparticle velocity, {strain:.1f}% (Fig. 8)")
            axes[1, k].set_title(f"{name}\nvelocity minus the affine field, {strain:.1f}%")
            axes[2, k].set_title(f"{name}\nparticle stress, {strain:.1f}% (Fig. 9)")
        fig.tight_layout()
        paths.append(out_dir / "compare_fields.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def format_comparison(rows: list[dict]) -> str:
    lines = [f"{'beta (1/Pa)':>12} {'max|dq|/q_CV (<4%)':>20} {'u final (Pa)':>13} "
             f"{'strain':>8}"]
    for r in rows:
        lines.append(f"{r['beta']:>12.3e} {r['q_difference_below_4pct']:>20.3f} "
                     f"{r['pore_pressure_final']:>13.3g} {r['axial_strain']:>8.4f}")
    return "\n".join(lines)
