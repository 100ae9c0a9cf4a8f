"""HDF5 result files: one per run (specimen preparation or biaxial test), and the B-value
tests of an output directory in one file.

Layout (SI units; compression positive; 2D tensors are (.., 2, 2) with 0 = x, 1 = y)::

    /                      attrs: kind ("specimen" | "biaxial" | "bvalue"), mode ("cv",
                           "drained", "coupled"), config (the run's Config as JSON),
                           created (UTC ISO time)
    /particles/            the final (specimen: consolidated) state, rows sorted by atom ID
        ids (N,) int64, positions (N,3) m, velocities (N,3) m/s,
        angular_velocities (N,3) rad/s, radii (N,) m, masses (N,) kg,
        stress (N,2,2) Pa          particle stress, Eq. (9)
    /walls/
        names (4,) str             left, right, bottom, top
        positions (4,) m           inner faces: x_left, x_right, y_bottom, y_top
    /timeseries/<column> (n,)      one resizable 1-D dataset per column, appended and
                                   flushed sample by sample (a killed run keeps its data);
                                   columns written by the biaxial test: time, step,
                                   axial_strain, lateral_strain, volumetric_strain,
                                   width, height, area, area_change_rel,
                                   sxx, syy, sxy (contact stress, Eq. 10), p, q, ratio,
                                   wall_sxx, wall_syy, wall_p, wall_q, stress_agreement_rel,
                                   coordination, inertial_number, kinetic_energy,
                                   position_/speed_/force_/external_force_/stress_<platen>;
                                   coupled runs add pore_pressure (mean, Pa),
                                   pore_pressure_axial/_lateral (on the platens),
                                   total_stress_<platen>, fluid_mass_lu,
                                   fluid_mass_change_rel, seepage_sxx/_syy/_q (the
                                   hydrodynamic forces' stress on the skeleton, Pa),
                                   lattice_edge_<platen> (index of the fluid cells next
                                   to it: a change is a node crossing), seconds_<part>,
                                   lbm_step;
                                   callers may add any further column (NaN-padded).
    /snapshots/<nnn>/          attrs: axial_strain, time; datasets as in /particles;
                                   <nnn> = 000, 001, ...
    /fluid/<nnn>/              coupled runs: attrs axial_strain; one dataset per fluid field
                                   of the lattice mid-plane (e.g. pressure (ny,nx) Pa,
                                   velocity (ny,nx,2) m/s, solid_fraction (ny,nx))
    /summary                   attrs: the run's summary (the dict the command returns; a
                                   None, e.g. B not measured, is the string "none")

A B-value file (``bvalue.h5``, kind "bvalue"; ``config`` and ``created`` of the last
sweep, which added to it) holds instead one group ``/beta_<beta>/`` per compressibility
(``<beta>`` as ``%.3g``): datasets time (s) and wall_fluid_stress (Pa), and attrs the row
of Table 2 (beta, B, the theories, steady, ...) with the config and the specimen_created
of its test.

A specimen file also holds, in ``/`` attrs: porosity, confining_stress (Pa),
compressibility_drained (C_s, 1/Pa), thickness (m), timestep (s), restart (path of the
LIGGGHTS restart file, relative to the HDF5 file) and the equilibrium measures. A biaxial
file holds the ``created`` of the specimen it sheared as ``specimen_created``.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
from pathlib import Path

import h5py
import numpy as np

PARTICLE_FIELDS = (
    "ids",
    "positions",
    "velocities",
    "angular_velocities",
    "radii",
    "masses",
    "stress",
)


class ResultFileError(ValueError):
    """A file given as a result file that is none (or of a kind the command cannot use)."""


def result_kind(path: Path) -> str:
    """The ``kind`` of a demlbm result file; ResultFileError when ``path`` is no HDF5 file
    (FileNotFoundError when it does not exist)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist")
    if not path.is_file() or not h5py.is_hdf5(path):
        raise ResultFileError(f"{path} is not an HDF5 result file of demlbm")
    with h5py.File(path, "r") as h5:
        return str(h5.attrs.get("kind", ""))


def config_json(config) -> str:
    """The configuration as a JSON string (stored in the file's attributes)."""
    return json.dumps(dataclasses.asdict(config), default=str)


#: the configuration sections that shape a DEM-CV result, and a coupled one
CV_SECTIONS = ("specimen", "material", "dem", "biaxial")
COUPLED_SECTIONS = CV_SECTIONS + ("fluid", "coupling")
#: ``[biaxial]`` keys that choose what a run writes, not what it computes
_SAMPLING_KEYS = ("snapshot_strains", "sample_strain")


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """What a result file says of its run: finished (it holds its summary, which a run
    writes last), the specimen it was sheared from (``specimen_created``) and its
    configuration (``config``, :func:`config_json`)."""

    finished: bool
    specimen_created: str
    config: str

    def matches(self, specimen_created: str, config, sections) -> bool:
        """Whether the run was sheared from the specimen ``specimen_created`` with the
        settings of ``sections`` of ``config`` (:func:`config_differences`)."""
        return (self.specimen_created == specimen_created
                and not config_differences(self.config, config, sections))


def run_record(path: Path) -> RunRecord | None:
    """The :class:`RunRecord` of the result file ``path``; None when there is no file."""
    if not path.is_file():
        return None
    with h5py.File(path, "r") as h5:
        return RunRecord("summary" in h5, str(h5.attrs.get("specimen_created", "")),
                         str(h5.attrs.get("config", "")))


def config_differences(stored: str, config, sections, ignore=()) -> list[str]:
    """``[section] key`` of each setting of ``sections`` where ``config`` differs from
    ``stored`` (a result file's ``config`` attribute, :func:`config_json`). Not counted:
    where a run samples (``snapshot_strains``, ``sample_strain``), an
    ``axial_strain_final`` below the stored one (a longer run holds the shorter one), and
    the settings named in ``ignore`` (as ``"[section] key"``)."""
    then_all = json.loads(stored or "{}")
    now_all = json.loads(config_json(config))
    differ = []
    for name in sections:
        then, now = then_all.get(name) or {}, now_all[name]
        for key in now:
            if name == "biaxial" and key in _SAMPLING_KEYS:
                continue
            if name == "biaxial" and key == "axial_strain_final":
                if then.get(key, -1.0) < now[key]:
                    differ.append(f"[{name}] {key}")
            elif then.get(key, object()) != now[key]:
                differ.append(f"[{name}] {key}")
    return [d for d in differ if d not in ignore]


#: the configuration sections that shape a B-value result, and the settings among them
#: that do not (each group holds one compressibility, which sets tau, whatever the list or
#: [fluid]'s own; of [biaxial], the platens' servo_gain and control_steps count)
BVALUE_SECTIONS = ("specimen", "material", "dem", "biaxial", "fluid", "coupling")
BVALUE_FREE = ("[fluid] compressibility", "[fluid] tau", "[coupling] bvalue_compressibilities",
               "[coupling] checkpoint_interval", "[coupling] loading_ramp_crossings",
               "[biaxial] axial_strain_final", "[biaxial] platen_velocity",
               "[biaxial] inertial_number")


def bvalue_rows(path: Path, config=None, specimen_created: str | None = None) -> list[dict]:
    """The Table 2 rows of a B-value result file (one group ``beta_<beta>`` each, the row in
    its attributes), in ascending beta. With ``config`` and ``specimen_created``: only the
    rows of tests run on that specimen with the same settings (:data:`BVALUE_SECTIONS`)."""
    rows = []
    with h5py.File(path, "r") as h5:
        for group in h5.values():
            attrs = {k: v.item() if isinstance(v, np.generic) else v
                     for k, v in group.attrs.items()}
            if "beta" not in attrs:
                continue          # a test killed while its group was written
            if config is not None and (
                    attrs.get("specimen_created") != specimen_created
                    or config_differences(attrs.get("config", ""), config, BVALUE_SECTIONS,
                                          BVALUE_FREE)):
                continue
            attrs.pop("config", None)
            attrs.pop("specimen_created", None)
            rows.append(attrs)
    return sorted(rows, key=lambda row: row["beta"])


class ResultFile:
    """An open HDF5 result file with the layout of this module's docstring.

    ``ResultFile(path, kind, config, mode)`` creates (truncates) the file;
    :func:`reopen_result` opens an existing one to append (restart from a checkpoint).
    """

    def __init__(self, path: Path, kind: str, config, mode: str = "", *,
                 _h5: h5py.File | None = None):
        self.path = Path(path)
        if _h5 is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            _h5 = h5py.File(self.path, "w")
            _h5.attrs.update(kind=kind, mode=mode, config=config_json(config),
                             created=datetime.datetime.now(datetime.timezone.utc).isoformat())
        self.h5 = _h5
        self._series = self.h5.require_group("timeseries")
        self._snapshots = self.h5.require_group("snapshots")
        self._fluid = self.h5.require_group("fluid")
        self._rows = max((len(ds) for ds in self._series.values()), default=0)

    def __enter__(self) -> ResultFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.h5.id.valid:
            self.h5.close()

    def set_attrs(self, **attrs) -> None:
        """Root attributes (numbers, strings); flushed."""
        self.h5.attrs.update({k: _attr(v) for k, v in attrs.items()})
        self.h5.flush()

    def append(self, row: dict[str, float]) -> None:
        """One time-series sample; a column seen for the first time is NaN-padded before."""
        for key in row:
            if key not in self._series:
                ds = self._series.create_dataset(
                    key,
                    shape=(self._rows,),
                    maxshape=(None,),
                    dtype="f8",
                    chunks=(256,),
                    fillvalue=np.nan,
                )
                ds[...] = np.nan
        for key, ds in self._series.items():
            ds.resize((self._rows + 1,))
            ds[self._rows] = row.get(key, np.nan)
        self._rows += 1
        self.h5.flush()

    def write_particles(
        self, particles: dict[str, np.ndarray], group: str = "particles", **attrs
    ) -> None:
        """Particle arrays (see :data:`PARTICLE_FIELDS`) into ``group``; flushed."""
        if group in self.h5:
            del self.h5[group]
        g = self.h5.create_group(group)
        for key in PARTICLE_FIELDS:
            if key in particles:
                g.create_dataset(key, data=particles[key], compression="gzip")
        g.attrs.update({k: _attr(v) for k, v in attrs.items()})
        self.h5.flush()

    def write_snapshot(
        self, particles: dict[str, np.ndarray], axial_strain: float, time: float
    ) -> None:
        """A particle snapshot at ``axial_strain`` under /snapshots/<nnn>."""
        name = f"snapshots/{len(self._snapshots):03d}"
        self.write_particles(particles, name, axial_strain=axial_strain, time=time)

    def write_fluid_field(self, fields: dict[str, np.ndarray], axial_strain: float) -> None:
        """Fluid fields of the lattice mid-plane under /fluid/<nnn> (coupled runs)."""
        g = self._fluid.create_group(f"{len(self._fluid):03d}")
        for key, value in fields.items():
            g.create_dataset(key, data=np.asarray(value), compression="gzip")
        g.attrs["axial_strain"] = axial_strain
        self.h5.flush()

    def write_walls(self, names, positions) -> None:
        """Platen names and inner-face positions (m) under /walls."""
        if "walls" in self.h5:
            del self.h5["walls"]
        g = self.h5.create_group("walls")
        g.create_dataset("names", data=np.array(names, dtype="S"))
        g.create_dataset("positions", data=np.asarray(positions, dtype=float))
        self.h5.flush()

    def write_summary(self, summary: dict) -> None:
        g = self.h5.require_group("summary")
        g.attrs.update({k: _attr(v) for k, v in summary.items()})
        self.h5.flush()


class DiscardedResult:
    """Stands in for :class:`ResultFile` on the MPI ranks other than 0: every rank of a
    parallel run runs the same loop (and the same collective calls), rank 0 alone writes."""

    def __enter__(self) -> DiscardedResult:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def _discard(self, *args, **kwargs) -> None:
        pass

    close = set_attrs = append = write_particles = write_snapshot = _discard
    write_fluid_field = write_walls = write_summary = _discard


def reopen_result(path: Path, rows: int, snapshots: int) -> ResultFile:
    """Open an existing result file to continue it: the time series are cut back to their
    first ``rows`` samples, and the particle snapshots and fluid fields to their first
    ``snapshots`` (those a checkpoint knows about), so that what a killed run wrote after
    its last checkpoint is written once again, not twice. ResultFileError when the file
    holds fewer than ``rows`` samples: it was written again since the checkpoint (a new run
    started over it), so the samples in between are gone."""
    h5 = h5py.File(path, "a")
    series = h5.require_group("timeseries")
    held = min((len(ds) for ds in series.values()), default=0)
    if held < rows:
        h5.close()
        raise ResultFileError(f"{path} holds {held} samples, its checkpoint expects {rows}: "
                              "the file was written again after the checkpoint, and a "
                              "restart would leave a gap; remove the checkpoint (the "
                              "directory next to it) and run without --restart to start "
                              "again")
    for ds in series.values():
        ds.resize((rows,))
    for group in (h5.require_group("snapshots"), h5.require_group("fluid")):
        for name in [n for n in group if int(n) >= snapshots]:
            del group[name]
    return ResultFile(path, str(h5.attrs.get("kind", "")), None, str(h5.attrs.get("mode", "")),
                      _h5=h5)


def _attr(value):
    if value is None:
        return "none"
    if isinstance(value, (Path, dict, list, tuple)):
        return json.dumps(value, default=str) if not isinstance(value, Path) else str(value)
    return value


@dataclasses.dataclass(frozen=True)
class Result:
    """A result file read back: root attributes, time series, final particles, snapshots,
    fluid fields and the summary of a finished run (empty before it finishes)."""

    attrs: dict
    timeseries: dict[str, np.ndarray]
    particles: dict[str, np.ndarray]
    walls: np.ndarray
    snapshots: list[dict]
    fluid: list[dict]
    summary: dict = dataclasses.field(default_factory=dict)


def read_result(path: Path) -> Result:
    """Read a result (or specimen) file written by :class:`ResultFile`."""
    with h5py.File(path, "r") as h5:
        attrs = dict(h5.attrs)
        series = {k: ds[...] for k, ds in h5.get("timeseries", {}).items()}
        particles = {k: ds[...] for k, ds in h5.get("particles", {}).items()}
        walls = h5["walls/positions"][...] if "walls" in h5 else np.full(4, np.nan)
        snapshots = []
        for name in sorted(h5.get("snapshots", {})):
            g = h5["snapshots"][name]
            snap = {k: ds[...] for k, ds in g.items()}
            snap.update(dict(g.attrs))
            snapshots.append(snap)
        fluid = [{**{k: ds[...] for k, ds in h5["fluid"][name].items()},
                  **dict(h5["fluid"][name].attrs)} for name in sorted(h5.get("fluid", {}))]
        summary = dict(h5["summary"].attrs) if "summary" in h5 else {}
    return Result(attrs=attrs, timeseries=series, particles=particles, walls=walls,
                  snapshots=snapshots, fluid=fluid, summary=summary)
