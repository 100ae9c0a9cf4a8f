"""The numba cache directory follows every source file of the package (lbm/__init__.py)."""

import os
from pathlib import Path

from numba.core import config

import lbm
from lbm.kernels.inplace import inplace_step


def _tree(root: Path, files: dict) -> Path:
    for name, text in files.items():
        path = root / "pkg" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "pkg"


def test_hash_changes_with_any_source_file(tmp_path):
    pkg = _tree(tmp_path, {"a.py": "x = 1\n", "kernels/b.py": "y = 2\n"})
    before = lbm.source_hash([pkg])
    assert lbm.source_hash([pkg]) == before                      # deterministic
    (pkg / "kernels" / "b.py").write_text("y = 3\n")             # a callee's file
    edited = lbm.source_hash([pkg])
    assert edited != before
    (pkg / "kernels" / "c.py").write_text("")                    # a new module
    added = lbm.source_hash([pkg])
    assert added not in (before, edited)
    (pkg / "notes.txt").write_text("not source")                 # not a .py file
    assert lbm.source_hash([pkg]) == added


def test_base_directory_from_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert lbm.kernel_cache_dir().parent == tmp_path
    exported = lbm.kernel_cache_dir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(exported))            # a child process
    assert lbm.kernel_cache_dir() == exported
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert lbm.kernel_cache_dir().parent == tmp_path / "xdg" / "demlbm"


def test_every_compiled_function_is_in_the_hashed_sources():
    """The cache directory is named after ``lbm``'s sources only, so no other package of
    demlbm may hold numba code (its edits would leave stale kernels in the cache)."""
    coupler = Path(lbm.__file__).resolve().parent.parent / "coupler"
    for path in sorted(coupler.rglob("*.py")):
        text = path.read_text()
        assert not any(word in text for word in ("njit", "@jit", "numba.jit", "from numba")), path


def test_kernels_are_cached_in_the_directory_of_these_sources():
    here = Path(config.CACHE_DIR)
    assert here.name == f"kernels-{lbm.source_hash(lbm._SOURCE_ROOTS)}"
    assert os.environ["NUMBA_CACHE_DIR"] == str(here)
    assert Path(inplace_step._cache._cache_path).is_relative_to(here)
