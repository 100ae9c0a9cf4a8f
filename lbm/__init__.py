"""demlbm's fluid half: the D3Q15 lattice Boltzmann solver (Section 2.2 of the paper).

Importing the package points numba's on-disk cache of compiled kernels (``cache=True``) at a
directory named after the package's sources, :func:`kernel_cache_dir`. Numba checks a cached
kernel against the source file of that function only, not against the files of the
functions it calls: after an edit of :mod:`lbm.kernels.rows` alone, the cached
:func:`lbm.kernels.inplace.inplace_step` would still run the old row code. With a directory
per version of the sources, every edit (or upgrade) starts a fresh cache.
"""

import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
#: packages whose sources name the cache directory: only ``lbm``, which holds every
#: numba-compiled function of the package (``coupler`` has none, so an edit there keeps the
#: compiled kernels; ``benchmarks`` has a few, each calling nothing outside its own file)
_SOURCE_ROOTS = (_HERE,)


def source_hash(roots) -> str:
    """Hex digest (16 characters) of the relative path and content of every ``*.py`` below
    ``roots``, in sorted order."""
    digest = hashlib.sha1()
    for root in roots:
        root = Path(root)
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def kernel_cache_dir(roots=_SOURCE_ROOTS) -> Path:
    """``$NUMBA_CACHE_DIR`` (else ``$XDG_CACHE_HOME`` or ``~/.cache``, then ``demlbm``), then
    ``kernels-<source_hash>``; ``$NUMBA_CACHE_DIR`` itself when it already is that directory
    (exported by an earlier import, in this process or in the one that started it)."""
    name = f"kernels-{source_hash(roots)}"
    base = os.environ.get("NUMBA_CACHE_DIR")
    if base and Path(base).name == name:
        return Path(base)
    if not base:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "demlbm"
    return Path(base) / name


def _use_kernel_cache_dir() -> None:
    """Set numba's cache directory before any kernel is decorated, and export it: numba
    rereads its settings from the environment whenever a ``NUMBA_*`` variable changes, and
    processes started from this one (MPI ranks) share the cache. Where the directory cannot
    be created, numba keeps its default (``__pycache__`` next to the sources)."""
    from numba.core import config

    path = kernel_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    config.CACHE_DIR = str(path)


_use_kernel_cache_dir()
