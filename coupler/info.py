"""``demlbm info``: what is installed, which versions, and what to do if not.

Each dependency is probed on its own, so one missing package never hides the
state of the others.
"""

from __future__ import annotations

import importlib
import os
import string
import subprocess
import tempfile
from pathlib import Path

_PYTHON_DEPENDENCIES = {
    "numpy": "pip install numpy (or: make setup)",
    "numba": "pip install numba (or: make setup)",
    "h5py": "pip install h5py (or: make setup)",
    "mpi4py": "pip install mpi4py; it needs the system Open MPI (apt-get install libopenmpi-dev)",
    "matplotlib": "pip install matplotlib (or: make setup)",
    "tqdm": "pip install tqdm (or: make setup)",
}


def _c_string(text: str) -> str:
    """A string read from a C library without the NUL bytes and whitespace around it.

    Open MPI's library version (4.1, through mpi4py) ends in the C string's terminating
    NUL, which made ``demlbm info`` binary to grep and put ``\\u0000`` into its JSON."""
    return text.strip("\x00" + string.whitespace)


def _python_dependency(name: str) -> dict:
    try:
        module = importlib.import_module(name)
    except ImportError as err:
        return {
            "found": False,
            "version": None,
            "error": str(err),
            "fix": _PYTHON_DEPENDENCIES[name],
        }
    return {"found": True, "version": getattr(module, "__version__", "unknown")}


def _mpi_library() -> dict:
    try:
        from mpi4py import MPI
    except ImportError as err:
        return {
            "found": False,
            "version": None,
            "error": str(err),
            "fix": _PYTHON_DEPENDENCIES["mpi4py"],
        }
    return {
        "found": True,
        "version": _c_string(MPI.Get_library_version()).splitlines()[0],
        "standard": "%d.%d" % MPI.Get_version(),
    }


def _liggghts() -> dict:
    """Open LIGGGHTS once without MPI and read its version banner from the log."""
    fix = (
        "apt-get update && apt-get install -y libliggghts3 liggghts (or: make setup); "
        "a custom build: set DEMLBM_LIGGGHTS_LIB=/path/to/libliggghts.so"
    )
    try:
        from coupler.liggghts import Liggghts, LiggghtsNotFound
    except ImportError as err:
        return {"found": False, "version": None, "error": str(err), "fix": fix}
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "log.liggghts"
        try:
            with Liggghts(log) as lmp:
                library = lmp.library_path
        except LiggghtsNotFound as err:
            return {"found": False, "version": None, "error": str(err), "fix": fix}
        banner = next(
            (_c_string(line) for line in log.read_text().splitlines()
             if line.startswith("LIGGGHTS")),
            "unknown",
        )
    return {"found": True, "version": banner, "library": library}


def _openmp_runtime() -> dict:
    """numba's OpenMP layer, which ``demlbm`` runs its kernels on when it loads
    (:mod:`coupler.threading_layer`); it needs the GNU OpenMP runtime."""
    try:
        importlib.import_module("numba.np.ufunc.omppool")
    except ImportError as err:
        return {"found": False, "version": None, "error": str(err),
                "fix": "apt-get install -y libgomp1 (or: make setup); without it the kernels "
                       "run on TBB, slower after other load on the cores (docs/status.md)"}
    return {"found": True, "version": "numba omp layer"}


def _liggghts_executable() -> dict:
    """The ``liggghts`` program's version banner from ``liggghts -h``; ``-log none``, as
    without it the program writes ``log.liggghts`` into the working directory."""
    try:
        out = subprocess.run(["liggghts", "-log", "none", "-h"], capture_output=True,
                             text=True, timeout=30)
    except FileNotFoundError:
        return {"found": False, "fix": "apt-get install -y liggghts"}
    first = next((ln for ln in out.stdout.splitlines() if ln.strip()), "")
    return {"found": True, "version": _c_string(first)}


def collect_info() -> dict:
    """All probes as one JSON-serialisable dict; ``ok`` is False if anything is missing."""
    deps = {name: _python_dependency(name) for name in _PYTHON_DEPENDENCIES}
    deps["mpi_library"] = _mpi_library()
    deps["liggghts_library"] = _liggghts()
    deps["liggghts_executable"] = _liggghts_executable()
    threads = None
    if deps["numba"]["found"]:
        deps["openmp_runtime"] = _openmp_runtime()
        import numba

        threads = numba.config.NUMBA_NUM_THREADS
    return {
        "ok": all(d["found"] for d in deps.values()),
        "numba_threads": threads,
        "cpu_count": os.cpu_count(),
        "dependencies": deps,
    }


def format_info(report: dict) -> str:
    lines = [f"numba threads: {report['numba_threads']}   cores: {report['cpu_count']}"]
    for name, dep in report["dependencies"].items():
        if dep["found"]:
            lines.append(f"  {name:<20} ok       {dep.get('version', '')}")
        else:
            lines.append(f"  {name:<20} MISSING  {dep.get('error', '')}")
            lines.append(f"  {'':<20} fix:     {dep['fix']}")
    lines.append("all dependencies found" if report["ok"] else "some dependencies are missing")
    return "\n".join(lines)
