"""Particle output for ParaView: legacy ASCII VTK polydata (no VTK library needed).

One file per snapshot: points at the particle centres (m) with point data ``radius`` (m),
``diameter`` (m, for ParaView's Glyph filter with scale by scalar), ``id``, ``velocity``
(m/s) and, when given, the in-plane particle stress of Eq. (9) as a 3 x 3 ``stress`` tensor
(Pa, compression positive, z row/column zero) with its ``pressure`` (sigma_1 + sigma_2)/2.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _block(values: np.ndarray) -> str:
    return "\n".join(" ".join(f"{v:.9g}" for v in row) for row in np.atleast_2d(values))


def write_particles_vtk(path: Path, particles: dict[str, np.ndarray]) -> Path:
    """Write ``particles`` (``positions`` (N,3), ``radii`` (N,), optional ``ids`` (N,),
    ``velocities`` (N,3), ``stress`` (N,2,2)) as a legacy VTK polydata file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pos, radii = particles["positions"], particles["radii"]
    n = len(radii)
    lines = ["# vtk DataFile Version 3.0", "demlbm particles (SI units)", "ASCII",
             "DATASET POLYDATA", f"POINTS {n} double", _block(pos),
             f"VERTICES {n} {2 * n}", "\n".join(f"1 {i}" for i in range(n)),
             f"POINT_DATA {n}",
             "SCALARS radius double 1", "LOOKUP_TABLE default", _block(radii[:, None]),
             "SCALARS diameter double 1", "LOOKUP_TABLE default", _block(2 * radii[:, None])]
    if "ids" in particles:
        lines += ["SCALARS id int 1", "LOOKUP_TABLE default",
                  "\n".join(str(int(i)) for i in particles["ids"])]
    if "velocities" in particles:
        lines += ["VECTORS velocity double", _block(particles["velocities"])]
    if "stress" in particles:
        s = particles["stress"]
        full = np.zeros((n, 3, 3))
        full[:, :2, :2] = s
        lines += ["SCALARS pressure double 1", "LOOKUP_TABLE default",
                  _block(0.5 * (s[:, 0, 0] + s[:, 1, 1])[:, None]),
                  "TENSORS stress double", _block(full.reshape(n * 3, 3))]
    path.write_text("\n".join(lines) + "\n")
    return path


def clear_snapshots(directory: Path) -> None:
    """Remove the snapshot files an earlier run left in ``directory`` (a new run writes its
    own; ParaView would read the old ones as frames of the same series)."""
    for stale in Path(directory).glob("snapshot_*.vtk"):
        stale.unlink()
