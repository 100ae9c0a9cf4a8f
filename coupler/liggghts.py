"""Thin, strict ctypes binding to LIGGGHTS 3.8 (``libliggghts.so.3``).

Modelled on the LAMMPS Python module: the C interface (``library.h``) is
declared once, the integer codes are named constants, ``Liggghts`` is a
context manager, and per-atom data comes out as zero-copy numpy views.

Facts of this LIGGGHTS build that shape the class (see
``/work/shared/reference/liggghts.md``; the others were seen while writing it):

* LIGGGHTS ends the whole process on any input error (``error->all``: ``exit(1)``;
  ``error->one``: ``MPI_Abort``, with the ERROR line written only to the *screen*,
  unflushed); Python cannot catch it.  So the binding checks in Python what it can
  before sending (``LiggghtsInputError``), keeps the log and the screen in files
  (``<log>``, ``<log>.screen``) made line buffered, and starts a small *error
  reporter* process that outlives a fatal exit: if this process dies without closing
  LIGGGHTS, the reporter copies LIGGGHTS' own ``ERROR`` line(s) and the log path to
  stderr.  (A C-level ``atexit`` callback does not work: it is not called on
  LIGGGHTS' error exit, and at a normal exit it runs after the interpreter is gone
  and segfaults.  ``-screen none`` crashes the mesh reader.)
* The C interface has no error query, no row count for local computes and no way to
  set variables other than the ``variable`` command; a redefined equal-style
  variable moves to the end of LIGGGHTS' list (see :meth:`Liggghts.set_variable`).
* Every instance after the first in a process prints ~240 "Style collision" lines
  to the C stderr; they are filtered out.
* The force of a setup (``run 0``) leaves out ``couple/lb/onetoone``'s arrays;
  :meth:`Liggghts.run` adds them so a hydrodynamic force acts on every step.
* Only one ``fix wall/gran`` may hold mesh walls; a mesh must span >= 1e-4 in
  coordinates; big triangles on a periodic box hit an assertion
  (:func:`write_platen_stl` tiles platens).

Units are whatever the input uses; the project uses ``units si`` throughout.
"""

from __future__ import annotations

import atexit
import ctypes
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path

import numpy as np

LIBRARY_NAME = "libliggghts.so.3"
LIBRARY_ENV = "DEMLBM_LIGGGHTS_LIB"

# Codes of lammps_extract_compute / lammps_extract_fix (LIGGGHTS library.cpp).
STYLE_GLOBAL = 0
STYLE_ATOM = 1
STYLE_LOCAL = 2
TYPE_SCALAR = 0
TYPE_VECTOR = 1
TYPE_ARRAY = 2

#: globals of lammps_extract_global (LIGGGHTS library.cpp) and their C types
GLOBAL_TYPES = {
    "dt": ctypes.c_double,
    **{f"box{a}{end}": ctypes.c_double for a in "xyz" for end in ("lo", "hi")},
    "natoms": ctypes.c_int64,   # bigint
    "nlocal": ctypes.c_int,
}

# Per-atom arrays (name in Atom::extract, columns, C type); 1 column = flat vector.
_ATOM_ARRAYS = {
    "x": (3, ctypes.c_double),
    "v": (3, ctypes.c_double),
    "omega": (3, ctypes.c_double),
    "f": (3, ctypes.c_double),
    "torque": (3, ctypes.c_double),
    "radius": (1, ctypes.c_double),
    "rmass": (1, ctypes.c_double),
    "id": (1, ctypes.c_int),
    "type": (1, ctypes.c_int),
}

# Names of the per-atom arrays that `fix couple/lb/onetoone` creates.
HYDRO_FORCE_ARRAY = "dragforce"
HYDRO_TORQUE_ARRAY = "hdtorque"

# The one `fix wall/gran` over all mesh walls (LIGGGHTS 3.8 allows only one for meshes).
WALL_GRAN_FIX = "mesh_walls"

# LIGGGHTS refuses a mesh whose node coordinates span less than this (MultiNodeMeshParallel).
MESH_MIN_SPAN = 1e-4

# Commands after which `run N pre no` is still safe (nothing to re-initialise);
# a redefined equal-style variable is the exception (see Liggghts.set_variable).
_SAFE_BETWEEN_RUNS = ("variable", "print")


# Exported C++ symbols (LIGGGHTS 3.8): Modify::find_compute_id(const char*) -> Compute*, and the
# row counters ComputePairGranLocal::count_pairs(int&) / count_wallcontacts(int&), whose int&
# argument is what ComputePairGranLocal::compute_local stores as size_local_rows.
_FIND_COMPUTE = "_ZN9LAMMPS_NS6Modify15find_compute_idEPKc"
_COUNT_ROWS = {False: "_ZN9LAMMPS_NS20ComputePairGranLocal11count_pairsERi",
               True: "_ZN9LAMMPS_NS20ComputePairGranLocal18count_wallcontactsERi"}
# FixContactHistory's per-atom history as pack/unpack buffers (used to fix the sign of
# symmetric history values, Liggghts.symmetrise_contact_history): Modify::find_fix_id(const
# char*) -> Fix*, FixContactHistory::size_restart(int) (buffer + 1), pack_exchange(int,
# double*) and unpack_exchange(int, double*) (npartner, then per partner: ID, dnum values).
_FIND_FIX = "_ZN9LAMMPS_NS6Modify11find_fix_idEPKc"
_HISTORY_METHODS = {"size": "_ZN9LAMMPS_NS17FixContactHistory12size_restartEi",
                    "pack": "_ZN9LAMMPS_NS17FixContactHistory13pack_exchangeEiPd",
                    "unpack": "_ZN9LAMMPS_NS17FixContactHistory15unpack_exchangeEiPd"}
_MODIFY_INDEX = 10
"""``LAMMPS::modify`` among the 14 leading class pointers of :class:`_LammpsHead` (memory,
error, universe, input, atom, update, neighbor, comm, domain, force, modify, ...)."""


class LiggghtsNotFound(ImportError):
    """The LIGGGHTS shared library could not be loaded."""


class LiggghtsInputError(ValueError):
    """A command or argument was rejected in Python, before LIGGGHTS saw it."""


# --------------------------------------------------------------------------- library


_LIBRARY: ctypes.CDLL | None = None
_LIBRARY_PATH: str | None = None


def load_library() -> ctypes.CDLL:
    """Load LIGGGHTS once and declare its C API.

    The library is ``$DEMLBM_LIGGGHTS_LIB`` (a custom build) or ``libliggghts.so.3``.
    """
    global _LIBRARY, _LIBRARY_PATH
    if _LIBRARY is not None:
        return _LIBRARY
    path = os.environ.get(LIBRARY_ENV) or LIBRARY_NAME
    try:
        lib = ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    except OSError as err:
        raise LiggghtsNotFound(
            f"cannot load LIGGGHTS library {path!r}: {err}. Install it with "
            "'apt-get install -y libliggghts3 liggghts' (or: make setup), or point "
            f"{LIBRARY_ENV} at a custom libliggghts.so"
        ) from err
    vp, cp, ci = ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int
    lib.lammps_open.argtypes = [
        ci,
        ctypes.POINTER(cp),
        vp,
        ctypes.POINTER(vp),
    ]  # MPI_Comm: see Liggghts
    lib.lammps_open.restype = None
    lib.lammps_open_no_mpi.argtypes = [ci, ctypes.POINTER(cp), ctypes.POINTER(vp)]
    lib.lammps_open_no_mpi.restype = None
    lib.lammps_close.argtypes = [vp]
    lib.lammps_close.restype = None
    lib.lammps_file.argtypes = [vp, cp]
    lib.lammps_file.restype = None
    lib.lammps_command.argtypes = [vp, cp]
    lib.lammps_command.restype = vp  # char* owned by LIGGGHTS' input buffer: not freed
    lib.lammps_free.argtypes = [vp]
    lib.lammps_free.restype = None
    lib.lammps_extract_global.argtypes = [vp, cp]
    lib.lammps_extract_global.restype = vp
    lib.lammps_extract_atom.argtypes = [vp, cp]
    lib.lammps_extract_atom.restype = vp
    lib.lammps_extract_compute.argtypes = [vp, cp, ci, ci]
    lib.lammps_extract_compute.restype = vp
    lib.lammps_extract_fix.argtypes = [vp, cp, ci, ci, ci, ci]
    lib.lammps_extract_fix.restype = vp
    lib.lammps_extract_variable.argtypes = [vp, cp, cp]
    lib.lammps_extract_variable.restype = vp
    lib.lammps_get_natoms.argtypes = [vp]
    lib.lammps_get_natoms.restype = ci
    lib.lammps_gather_atoms.argtypes = [vp, cp, ci, ci, vp]
    lib.lammps_gather_atoms.restype = None
    # C++ methods for the per-rank row count of local computes (see Liggghts.local_rows);
    # lib[name] makes a new function object each time: keep the declared ones
    lib.find_compute_id = lib[_FIND_COMPUTE]
    lib.find_compute_id.argtypes = [vp, cp]
    lib.find_compute_id.restype = vp
    lib.count_local_rows = {}
    for wall, name in _COUNT_ROWS.items():
        lib.count_local_rows[wall] = lib[name]
        lib.count_local_rows[wall].argtypes = [vp, ctypes.POINTER(ci)]
        lib.count_local_rows[wall].restype = ci
    lib.find_fix_id = lib[_FIND_FIX]
    lib.find_fix_id.argtypes = [vp, cp]
    lib.find_fix_id.restype = vp
    lib.contact_history = {}
    for key, name in _HISTORY_METHODS.items():
        lib.contact_history[key] = lib[name]
        lib.contact_history[key].argtypes = [vp, ci] if key == "size" else [vp, ci, vp]
        lib.contact_history[key].restype = ci
    _LIBRARY, _LIBRARY_PATH = lib, path
    return lib


# --------------------------------------------------------------------------- error reporter

_REPORTER_SOURCE = r"""
import signal, sys
# a batch system may signal every process of the job: the run stops on it in order
# (coupler.interrupt), and this process must live on to hear how it ended
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
fd, log, screen = int(sys.argv[1]), sys.argv[2], sys.argv[3]
data = b""
while True:
    chunk = __import__("os").read(fd, 64)
    if not chunk:
        break
    data += chunk
if b"closed" in data:
    sys.exit(0)
errors = []
for path in (log, screen):
    try:
        lines = open(path, errors="replace").read().splitlines()
    except OSError:
        lines = []
    errors += [ln for ln in lines if ln.lstrip().startswith("ERROR") and ln not in errors]
if errors:
    sys.stderr.write("\n".join(errors) + "\n")
    sys.stderr.write("LIGGGHTS stopped the process; its log (the run up to the error) is "
                     + log + "\n")
else:
    sys.stderr.write("the process ended while LIGGGHTS was open (no ERROR line in its log); "
                     "log: " + log + "\n")
sys.stderr.flush()
"""


class _ErrorReporter:
    """A child process that reports LIGGGHTS' fatal error after this process dies.

    It holds the read end of a pipe whose write end only this process has.  A
    clean close (or a normal interpreter exit) writes ``closed``; any other end
    of this process (LIGGGHTS' ``exit(1)``, ``MPI_Abort``, a crash) leaves the
    pipe silent at EOF, and the reporter prints the log's ``ERROR`` lines and
    the log path to the inherited stderr. It runs in a session of its own and
    ignores SIGINT and SIGTERM, so that the signals that stop a run in order do
    not end it first.
    """

    def __init__(self, log_path: Path, screen_path: Path):
        read_fd, self._write_fd = os.pipe()
        os.set_inheritable(read_fd, True)
        self._proc = subprocess.Popen(
            [
                sys.executable,
                "-S",
                "-c",
                _REPORTER_SOURCE,
                str(read_fd),
                str(log_path),
                str(screen_path),
            ],
            pass_fds=(read_fd,),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            start_new_session=True,   # Ctrl-C at the terminal reaches its process group only
        )
        os.close(read_fd)
        atexit.register(self.disarm)

    def disarm(self) -> None:
        """Tell the reporter the process is ending normally (idempotent)."""
        if self._write_fd is None:
            return
        try:
            os.write(self._write_fd, b"closed")
        finally:
            os.close(self._write_fd)
            self._write_fd = None
        self._proc.wait()
        atexit.unregister(self.disarm)


# --------------------------------------------------------------------------- helpers


def _check_command(cmd: str) -> bytes:
    if not isinstance(cmd, str):
        raise LiggghtsInputError(f"a LIGGGHTS command must be a str, got {type(cmd).__name__}")
    text = cmd.strip()
    if not text:
        raise LiggghtsInputError("empty LIGGGHTS command; pass a command such as 'run 100'")
    if "\n" in text:
        raise LiggghtsInputError(
            f"one command per call, got several lines: {text!r}; use commands([...])"
        )
    try:
        return text.encode("ascii")
    except UnicodeEncodeError as err:
        raise LiggghtsInputError(
            f"LIGGGHTS commands must be ASCII, got {text!r} (character {err.object[err.start]!r})"
        ) from None


def _vec3(values, name: str) -> tuple[float, float, float]:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise LiggghtsInputError(f"{name} must be 3 finite numbers, got {values!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])


def _fmt(x: float) -> str:
    return repr(float(x))


class _LammpsHead(ctypes.Structure):
    """Leading members of ``class LAMMPS`` (lammps.h of LIGGGHTS 3.8: 14 class pointers,
    ``MPI_Comm world``, then ``FILE *infile, *screen, *logfile``; no vtable)."""

    _fields_ = [
        ("classes", ctypes.c_void_p * 14),
        ("world", ctypes.c_void_p),
        ("infile", ctypes.c_void_p),
        ("screen", ctypes.c_void_p),
        ("logfile", ctypes.c_void_p),
    ]


_IOLBF = 1  # glibc setvbuf mode: line buffered


def _stdout_target() -> Path | None:
    """What this process' fd 1 is (LIGGGHTS' screen when no ``-screen`` is given)."""
    try:
        return Path(os.readlink("/proc/self/fd/1"))
    except OSError:
        return None


def _line_buffer_outputs(handle: ctypes.c_void_p, log_path: Path, screen_path: Path | None) -> bool:
    """Make LIGGGHTS' log and screen files line buffered, so that nothing is lost when
    LIGGGHTS aborts (``error->one`` writes its ERROR line only to the screen, without a
    flush, and calls ``MPI_Abort``).  The FILE pointers are read from the LAMMPS object
    and used only if they verifiably are the files we opened; returns whether they were."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.fileno.argtypes = [ctypes.c_void_p]
        libc.fileno.restype = ctypes.c_int
        libc.setvbuf.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_size_t]
        libc.setvbuf.restype = ctypes.c_int
    except OSError:
        return False
    head = _LammpsHead.from_address(handle.value)
    targets = [(head.logfile, log_path)]
    if screen_path is not None:
        targets.append((head.screen, screen_path))
    done = True
    for fp, path in targets:
        fd = libc.fileno(fp) if fp else -1
        try:
            same = (
                fd >= 0
                and Path(os.readlink(f"/proc/self/fd/{fd}")).resolve() == Path(path).resolve()
            )
        except OSError:
            same = False
        if same:
            libc.setvbuf(fp, None, _IOLBF, 0)
        done = done and same
    return done


@contextmanager
def _quiet_style_collisions():
    """Drop the ~240 "WARNING! Style collision detected!" lines that LIGGGHTS writes to
    the C stderr on every instance after the first in a process (its contact-model
    registry is static); every other line written meanwhile is passed on."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            text = capture.read().decode(errors="replace")
    kept = [ln for ln in text.splitlines() if "collision detected" not in ln]
    if kept:
        sys.stderr.write("\n".join(kept) + "\n")


# --------------------------------------------------------------------------- the class


class Liggghts:
    """One LIGGGHTS instance driven through its C library.

    Parameters
    ----------
    log_path:
        LIGGGHTS' log file (``-log``); every command and LIGGGHTS' messages go
        there.  Its directory is created.  Keep it: on a LIGGGHTS error it holds
        the error line and everything before it.
    comm:
        An mpi4py communicator to run on (``lammps_open``); ``None`` runs on
        ``MPI_COMM_WORLD`` through ``lammps_open_no_mpi``.
    screen:
        ``True`` shows LIGGGHTS' screen output (thermo lines, warnings) on stdout,
        line buffered.  By default it goes to ``<log>.screen`` next to the log
        (not ``-screen none``: that crashes this build when it reads a mesh).

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, log_path, comm=None, screen: bool = False):
        self._lib = load_library()
        self.library_path = _LIBRARY_PATH
        self.log_path = Path(log_path).resolve()
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        try:
            str(self.log_path).encode("ascii")
        except UnicodeEncodeError:
            raise LiggghtsInputError(
                f"log path must be ASCII for LIGGGHTS: {self.log_path}"
            ) from None
        self.comm = comm
        self.rank = 0 if comm is None else comm.Get_rank()
        # LIGGGHTS' "screen" goes to a file next to the log: some errors (error->one,
        # then MPI_Abort) are written only there, and `-screen none` crashes mesh reading.
        self.screen_path = self.log_path.with_name(self.log_path.name + ".screen")
        args = [
            "liggghts",
            "-log",
            str(self.log_path),
            "-echo",
            "log",
        ]
        if not screen:  # without -screen LIGGGHTS' screen is the C stdout
            args += ["-screen", str(self.screen_path)]
        argv = (ctypes.c_char_p * len(args))(*[a.encode() for a in args])
        handle = ctypes.c_void_p()
        self._reporter = _ErrorReporter(self.log_path, self.screen_path) if self.rank == 0 else None
        with _quiet_style_collisions():
            self._open(args, argv, handle, comm)
        if not handle.value:
            raise RuntimeError(f"lammps_open returned no instance; see {self.log_path}")
        self._handle = handle
        self.line_buffered = _line_buffer_outputs(
            handle, self.log_path, _stdout_target() if screen else self.screen_path
        )
        self._needs_setup = True
        self._fresh_setup = False
        self._hydro_fix: str | None = None
        self._moving: dict[str, str] = {}
        self._servos: dict[str, str] = {}
        self._walls: list[str] = []
        self._wall_material = None
        self._equal_vars: set[bytes] = set()

    def _open(self, args, argv, handle, comm) -> None:
        if comm is None:
            self._lib.lammps_open_no_mpi(len(args), argv, ctypes.byref(handle))
        else:
            from mpi4py import MPI

            # MPI_Comm is a pointer in Open MPI and an int in MPICH: pass it by value.
            comm_type = (
                ctypes.c_int
                if MPI._sizeof(MPI.Comm) == ctypes.sizeof(ctypes.c_int)
                else ctypes.c_void_p
            )
            comm_value = comm_type.from_address(MPI._addressof(comm))
            self._lib.lammps_open.argtypes = [
                ctypes.c_int,
                ctypes.POINTER(ctypes.c_char_p),
                comm_type,
                ctypes.POINTER(ctypes.c_void_p),
            ]
            self._lib.lammps_open(len(args), argv, comm_value, ctypes.byref(handle))

    # ----------------------------------------------------------------- lifetime

    def close(self) -> None:
        """Destroy the LIGGGHTS instance (idempotent); the log is closed and kept."""
        if getattr(self, "_handle", None) is not None:
            self._lib.lammps_close(self._handle)
            self._handle = None
        if getattr(self, "_reporter", None) is not None:
            self._reporter.disarm()
            self._reporter = None

    def __enter__(self) -> Liggghts:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _ptr(self) -> ctypes.c_void_p:
        if self._handle is None:
            raise RuntimeError("this Liggghts instance is closed")
        return self._handle

    # ----------------------------------------------------------------- input

    def command(self, cmd: str) -> None:
        """Send one command.  Checked in Python first (non-empty, one line, ASCII).

        A LIGGGHTS error in the command ends the process (LIGGGHTS' ``ERROR``
        line and the log path are printed to stderr).
        """
        data = _check_command(cmd)
        words = data.split()
        word = words[0].decode()
        if word == "variable" and len(words) > 2 and words[2] == b"equal":
            # a redefined equal-style variable moves in LIGGGHTS' list: fixes must re-init
            if words[1] in self._equal_vars:
                self._needs_setup = True
            self._equal_vars.add(words[1])
        if word == "fix_modify" and len(words) > 2 and words[2] == b"servo/target_val":
            self._lib.lammps_command(self._ptr(), data)  # a parameter only: no setup needed
            return
        if word == "run":
            self._needs_setup = False
            # after a bare setup (`run 0`), forces lack the hydrodynamic arrays (see run())
            self._fresh_setup = data.split()[1:2] == [b"0"] and b" pre no" not in data
        elif word not in _SAFE_BETWEEN_RUNS:
            self._needs_setup = True
        self._lib.lammps_command(self._ptr(), data)

    def commands(self, cmds: Iterable[str]) -> None:
        """Send commands one by one; all are checked before the first is sent."""
        cmds = list(cmds)
        for c in cmds:
            _check_command(c)
        for c in cmds:
            self.command(c)

    def file(self, path) -> None:
        """Run an input script (must exist)."""
        p = Path(path)
        if not p.is_file():
            raise LiggghtsInputError(f"LIGGGHTS input file not found: {p}")
        self._needs_setup = True
        self._lib.lammps_file(self._ptr(), str(p).encode("ascii"))

    def setup(self) -> None:
        """``run 0``: set up forces and neighbour lists after a change of the system.

        :meth:`run` calls it when needed; call it yourself before reading forces of a
        new configuration or before the first :meth:`set_hydrodynamics`.
        """
        self.command("run 0 post no")

    def run(self, n: int) -> None:
        """Advance ``n`` DEM steps.

        Always ``run n pre no post no`` (no re-initialisation, negligible overhead),
        preceded by :meth:`setup` (``run 0``) when anything but ``variable``/``print``
        commands was sent since the last run.  Hydrodynamic forces set with
        :meth:`set_hydrodynamics` act on every one of the ``n`` steps.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise LiggghtsInputError(f"run needs a non-negative integer number of steps, got {n!r}")
        if self._needs_setup:
            self.setup()
        if self._fresh_setup and self._hydro_fix is not None:
            # The setup force lacks couple/lb/onetoone's arrays (seen: the first half-kick
            # after a setup missed them), so add them by hand before the first step.
            self.forces()[:] += self._hydro_array(HYDRO_FORCE_ARRAY)
            self.torques()[:] += self._hydro_array(HYDRO_TORQUE_ARRAY)
        self.command(f"run {int(n)} pre no post no")
        self._fresh_setup = False

    # ----------------------------------------------------------------- globals

    def extract_global(self, name: str):
        """Value of a global of :data:`GLOBAL_TYPES` (read with its C type)."""
        ctype = GLOBAL_TYPES.get(name)
        if ctype is None:
            raise LiggghtsInputError(f"extract_global reads {', '.join(GLOBAL_TYPES)}; "
                                     f"not {name!r}")
        ptr = self._lib.lammps_extract_global(self._ptr(), name.encode())
        if not ptr:
            raise LiggghtsInputError(f"LIGGGHTS has no global named {name!r}")
        return ctype.from_address(ptr).value

    @property
    def natoms(self) -> int:
        """Total number of atoms on all ranks."""
        return int(self.extract_global("natoms"))

    @property
    def nlocal(self) -> int:
        """Number of atoms owned by this rank (rows of the per-atom views)."""
        return int(self.extract_global("nlocal"))

    @property
    def timestep(self) -> float:
        """DEM time step (s); setting it sends ``timestep``."""
        return float(self.extract_global("dt"))

    @timestep.setter
    def timestep(self, dt: float) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise LiggghtsInputError(
                f"timestep must be a positive finite number of seconds, got {dt!r}"
            )
        self.command(f"timestep {_fmt(dt)}")

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo(3), hi(3)) of the simulation box."""
        lo = [self.extract_global(f"box{a}lo") for a in "xyz"]
        hi = [self.extract_global(f"box{a}hi") for a in "xyz"]
        return np.array(lo), np.array(hi)

    # ----------------------------------------------------------------- computes, fixes, variables

    def _compute(self, cid: str, style: int, ctype: int) -> int:
        ptr = self._lib.lammps_extract_compute(self._ptr(), cid.encode(), style, ctype)
        if not ptr:
            raise LiggghtsInputError(
                f"compute {cid!r} not found or has no such data (style {style}, type {ctype})"
            )
        return ptr

    def compute_scalar(self, cid: str) -> float:
        """Global scalar of compute ``cid`` (invoked if not current)."""
        return ctypes.c_double.from_address(self._compute(cid, STYLE_GLOBAL, TYPE_SCALAR)).value

    def compute_local_array(self, cid: str, ncols: int, nrows: int) -> np.ndarray:
        """Local array of compute ``cid`` (e.g. ``pair/gran/local``), shape (nrows, ncols), a copy.

        LIGGGHTS' C interface does not expose the row count of a local compute:
        pass it (:meth:`pair_contacts` counts rows for you on one rank).  With
        ``nrows == 0`` an empty array is returned without touching the compute
        (LIGGGHTS hands out no array then).
        """
        if nrows < 0 or ncols < 1:
            raise LiggghtsInputError(f"need nrows >= 0 and ncols >= 1, got {nrows}, {ncols}")
        if nrows == 0:
            return np.zeros((0, ncols))
        ptr = self._compute(cid, STYLE_LOCAL, TYPE_ARRAY)
        rows = ctypes.cast(ptr, ctypes.POINTER(ctypes.POINTER(ctypes.c_double)))
        return np.ctypeslib.as_array(rows[0], (nrows, ncols)).copy()

    def add_pair_contacts(
        self, cid: str = "contacts", keywords: Iterable[str] = ("id", "force", "delta")
    ):
        """Define ``compute cid all pair/gran/local id ...`` plus helpers that count its rows.

        ``id`` is always included (it is what the row count is taken from).
        """
        kws = list(dict.fromkeys(["id", *keywords]))
        widths = {
            "pos": 6,
            "vel": 6,
            "id": 3,
            "force": 3,
            "force_normal": 3,
            "force_tangential": 3,
            "torque": 3,
            "contactArea": 1,
            "delta": 1,
            "contactPoint": 3,
        }
        unknown = [k for k in kws if k not in widths]
        if unknown:
            raise LiggghtsInputError(
                f"pair/gran/local keyword(s) not supported here: {unknown}; "
                f"choose from {sorted(widths)}"
            )
        order = [
            "pos",
            "vel",
            "id",
            "force",
            "force_normal",
            "force_tangential",
            "torque",
            "contactArea",
            "delta",
            "contactPoint",
        ]  # LIGGGHTS' fixed output order
        layout, col = {}, 0
        for k in order:
            if k in kws:
                layout[k] = slice(col, col + widths[k])
                col += widths[k]
        id_col = layout["id"].start + 1
        self.commands(
            [
                f"compute {cid} all pair/gran/local {' '.join(kws)}",
                f"compute {cid}_nsum all reduce sum c_{cid}[{id_col}]",
                f"compute {cid}_nave all reduce ave c_{cid}[{id_col}]",
            ]
        )
        self._contact_layouts = getattr(self, "_contact_layouts", {})
        self._contact_layouts[cid] = (layout, col)
        return layout

    def pair_contacts(self, cid: str = "contacts") -> dict[str, np.ndarray]:
        """Current pair contacts of a compute made by :meth:`add_pair_contacts`, by keyword.

        Rows are contacts (no fixed order); on several ranks every rank gets all of them
        (:meth:`gather_local_array`; collective).
        """
        layout, ncols = self._contact_layouts[cid]
        data = self.gather_local_array(cid, ncols)
        return {k: data[:, s] for k, s in layout.items()}

    def local_rows_total(self, cid: str) -> int:
        """Rows of local compute ``cid`` over all ranks, from its reduce computes
        ``{cid}_nsum`` / ``{cid}_nave`` (sum and mean of an atom-ID column, never 0 per row)."""
        total = self.compute_scalar(f"{cid}_nsum")
        return 0 if total == 0 else int(round(total / self.compute_scalar(f"{cid}_nave")))

    def local_rows(self, cid: str, wall: bool = False) -> int:
        """Rows of this rank's part of the ``pair/gran/local`` (``wall``: ``wall/gran/local``)
        compute ``cid``, as of its last invocation.

        LIGGGHTS' C API has no row count of a local compute. Its
        ``ComputePairGranLocal::compute_local`` sets ``size_local_rows`` to what
        ``count_pairs`` / ``count_wallcontacts`` return through their ``int&`` argument, so
        this calls that exported method on the compute object (``Modify::find_compute_id``).
        :meth:`gather_local_array` checks the counts against :meth:`local_rows_total`.
        """
        head = _LammpsHead.from_address(self._ptr().value)
        compute = self._lib.find_compute_id(head.classes[_MODIFY_INDEX], cid.encode())
        if not compute:
            raise LiggghtsInputError(f"compute {cid!r} not found")
        rows = ctypes.c_int(0)
        self._lib.count_local_rows[bool(wall)](compute, ctypes.byref(rows))
        return rows.value

    def symmetrise_contact_history(self, columns: slice, scratch: Path) -> int:
        """Make history values ``columns`` (of the ``dnum`` per contact) non-negative in every
        atom's copy of its contacts' history; returns the number of copies changed.

        Why: ``fix contacthistory`` keeps one history per contact in the neighbour list and,
        when it hands the history to the atoms (re-neighbouring, restart files), gives the
        second atom of a pair the value negated for every value registered with newtonflag
        1. That is right for the tangential spring (a vector) but LIGGGHTS 3.8's
        ``edinburgh/stiffness`` registers its scalars (maximum plastic overlap, last
        overlap, adhesion stiffness, pull-off force; all >= 0) with newtonflag 1 too. A
        rank that builds the pair from the second atom's side (a contact cut by a processor
        boundary, or any pair whose atoms change order, e.g. by ``atom_modify sort``) then
        reads a negative maximum overlap, and the contact restarts on its loading branch
        (measured: the force is K^n delta instead of the unloading value, 1.01-42 times the
        serial one, on 22 of 106 contacts of the 64-particle specimen on 2 ranks).

        Call before the first run after ``read_restart``: a ``write_restart`` to
        ``scratch`` (removed) initialises LIGGGHTS, which creates the history fix from the
        restart file without building neighbour lists, then the atoms' copies are rewritten.
        """
        self.command(f"write_restart {scratch}")
        if self.rank == 0:
            scratch.unlink()
        head = _LammpsHead.from_address(self._ptr().value)
        fix = self._lib.find_fix_id(head.classes[_MODIFY_INDEX], b"contacthistory")
        if not fix:
            raise LiggghtsInputError("no fix contacthistory: the pair style keeps no history")
        calls, changed = self._lib.contact_history, 0
        for i in range(self.nlocal):
            buf = np.empty(calls["size"](fix, i) - 1)
            if calls["pack"](fix, i, buf.ctypes.data) != len(buf):
                raise RuntimeError("FixContactHistory::pack_exchange: unexpected size")
            npartner = int(buf[:1].view(np.int64)[0])
            if npartner == 0:
                continue
            rows = buf[1:].reshape(npartner, -1)[:, 1:]     # the partner ID column dropped
            if rows.shape[1] < (columns.stop or 0):
                raise LiggghtsInputError(f"contact history has {rows.shape[1]} values per "
                                         f"contact, fewer than columns {columns}")
            changed += int(np.count_nonzero(rows[:, columns] < 0))
            rows[:, columns] = np.abs(rows[:, columns])
            calls["unpack"](fix, i, buf.ctypes.data)
        return changed

    def gather_local_array(self, cid: str, ncols: int, wall: bool = False) -> np.ndarray:
        """All rows of local compute ``cid`` (with reduce computes as in
        :meth:`local_rows_total`), shape (rows, ncols): on one rank its array; on several,
        every rank's rows in rank order, on every rank (collective)."""
        total = self.local_rows_total(cid)
        if self.comm is None or self.comm.Get_size() == 1:
            return self.compute_local_array(cid, ncols, total)
        parts = self.comm.allgather(self.compute_local_array(cid, ncols,
                                                            self.local_rows(cid, wall)))
        data = np.concatenate(parts)
        if len(data) != total:
            raise RuntimeError(
                f"compute {cid!r}: the ranks hold {[len(p) for p in parts]} rows, "
                f"{total} in all by its reduce computes; this LIGGGHTS build does not "
                "count local rows as coupler.liggghts.Liggghts.local_rows expects")
        return data

    def fix_vector(self, fid: str, n: int) -> np.ndarray:
        """First ``n`` entries of the global vector of fix ``fid``."""
        out = np.empty(n)
        for i in range(n):
            ptr = self._lib.lammps_extract_fix(
                self._ptr(), fid.encode(), STYLE_GLOBAL, TYPE_VECTOR, i, 0
            )
            if not ptr:
                raise LiggghtsInputError(f"fix {fid!r} not found or has no global vector")
            out[i] = ctypes.c_double.from_address(ptr).value
            self._lib.lammps_free(ptr)
        return out

    def variable(self, name: str) -> float:
        """Value of an equal-style variable (evaluated now)."""
        # a group name no group has: an atom-style variable then reads as "none" (NULL)
        # instead of LIGGGHTS looking up a NULL group name (a segmentation fault)
        ptr = self._lib.lammps_extract_variable(self._ptr(), name.encode(), b"")
        if not ptr:
            raise LiggghtsInputError(f"no equal-style variable named {name!r}")
        value = ctypes.c_double.from_address(ptr).value
        self._lib.lammps_free(ptr)
        return value

    def set_variable(self, name: str, value: float) -> None:
        """(Re)define equal-style variable ``name`` as a number.

        A *re*definition makes the next :meth:`run` set up first: this LIGGGHTS moves a
        redefined equal-style variable to the end of its list, so fixes that looked it
        up at setup (``move/mesh linear/variable``, servo ``target_val v_...``) would
        read another variable under ``run pre no`` (seen: the servo read 0 and stopped).
        """
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value)):
            raise LiggghtsInputError(f"variable {name} must be a finite number, got {value!r}")
        if not (name.replace("_", "").isalnum() and name.isascii()):
            raise LiggghtsInputError(f"variable names are letters, digits and '_', got {name!r}")
        self.command(f"variable {name} equal {_fmt(value)}")

    # ----------------------------------------------------------------- per-atom views

    def _atom(self, name: str) -> np.ndarray:
        ncols, ctype = _ATOM_ARRAYS[name]
        n = self.nlocal
        ptr = self._lib.lammps_extract_atom(self._ptr(), name.encode())
        if not ptr:
            raise LiggghtsInputError(
                f"atom array {name!r} does not exist (atom_style granular needed)"
            )
        if ncols == 1:
            return (
                np.ctypeslib.as_array(ctypes.cast(ptr, ctypes.POINTER(ctype)), (n,))
                if n
                else np.zeros(0, ctype)
            )
        rows = ctypes.cast(ptr, ctypes.POINTER(ctypes.POINTER(ctype)))
        if n == 0:
            return np.zeros((0, ncols))
        return np.ctypeslib.as_array(rows[0], (n, ncols))  # LAMMPS arrays are contiguous

    def positions(self) -> np.ndarray:
        """(nlocal, 3) view of positions (m).  Rows are local atoms in LIGGGHTS' current
        local order (changes at re-neighbouring): re-extract after every ``run``."""
        return self._atom("x")

    def velocities(self) -> np.ndarray:
        """(nlocal, 3) view of velocities (m/s); local atoms, current order."""
        return self._atom("v")

    def angular_velocities(self) -> np.ndarray:
        """(nlocal, 3) view of angular velocities (rad/s); local atoms, current order."""
        return self._atom("omega")

    def forces(self) -> np.ndarray:
        """(nlocal, 3) view of total forces (N) of the last step; local atoms, current order."""
        return self._atom("f")

    def torques(self) -> np.ndarray:
        """(nlocal, 3) view of total torques (N m) of the last step; local atoms, current order."""
        return self._atom("torque")

    def radii(self) -> np.ndarray:
        """(nlocal,) view of radii (m); local atoms, current order."""
        return self._atom("radius")

    def masses(self) -> np.ndarray:
        """(nlocal,) view of per-atom masses (kg); local atoms, current order."""
        return self._atom("rmass")

    def ids(self) -> np.ndarray:
        """(nlocal,) view of atom IDs (int32); local atoms, current order."""
        return self._atom("id")

    def types(self) -> np.ndarray:
        """(nlocal,) view of atom types; local atoms, current order."""
        return self._atom("type")

    def local_index(self, ids) -> np.ndarray:
        """Local row of each atom ID in ``ids`` (k,) -> (k,); -1 where this rank does not own it.

        Built from :meth:`ids` on each call (local order changes at re-neighbouring).
        """
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        tags = self.ids()
        if len(tags) == 0:
            return np.full(len(ids), -1, dtype=np.int64)
        order = np.argsort(tags, kind="stable")
        sorted_tags = tags[order]
        pos = np.clip(np.searchsorted(sorted_tags, ids), 0, len(tags) - 1)
        return np.where(sorted_tags[pos] == ids, order[pos], -1)

    @property
    def ranks(self) -> int:
        """Number of MPI ranks this instance runs on."""
        return 1 if self.comm is None else self.comm.Get_size()

    def by_id(self, name: str) -> np.ndarray:
        """Copy of per-atom array ``name`` (``x``, ``v``, ``omega``, ``f``, ``radius``,
        ``rmass``, ``id``, ...) with rows sorted by atom ID: this rank's atoms on one rank,
        all atoms on every rank on several (:meth:`gather_atoms`, collective)."""
        if self.ranks > 1:
            return self.gather_atoms(name)
        return self._atom(name)[np.argsort(self.ids())].copy()

    def gather_atoms(self, name: str) -> np.ndarray:
        """Copy of per-atom array ``name`` (a key of the per-atom views: ``x``, ``v``,
        ``omega``, ``radius``, ...) of *all* atoms, rows by atom ID (row = ID - 1), on every
        rank: ``lammps_gather_atoms`` (collective; IDs must be 1..natoms)."""
        ncols, ctype = _ATOM_ARRAYS[name]
        n = self.natoms
        out = np.zeros(n * ncols, dtype=np.float64 if ctype is ctypes.c_double else np.int32)
        if n:
            self._lib.lammps_gather_atoms(self._ptr(), name.encode(),
                                          1 if ctype is ctypes.c_double else 0, ncols,
                                          out.ctypes.data)
        return out.reshape(n, ncols) if ncols > 1 else out

    # ----------------------------------------------------------------- hydrodynamic forces

    def enable_hydrodynamics(self, fix_id: str = "lbcouple") -> None:
        """``fix fix_id all couple/lb/onetoone``: per-atom ``dragforce`` and ``hdtorque``
        arrays that LIGGGHTS adds to every atom's force and torque at every step."""
        self.command(f"fix {fix_id} all couple/lb/onetoone")
        self._hydro_fix = fix_id

    def _hydro_array(self, name: str) -> np.ndarray:
        if self._hydro_fix is None:
            raise LiggghtsInputError("call enable_hydrodynamics() (fix couple/lb/onetoone) first")
        n = self.nlocal
        ptr = self._lib.lammps_extract_fix(self._ptr(), name.encode(), STYLE_ATOM, TYPE_ARRAY, 0, 0)
        if not ptr:
            raise RuntimeError(
                f"per-atom array {name!r} of couple/lb/onetoone not found; run setup() first"
            )
        rows = ctypes.cast(ptr, ctypes.POINTER(ctypes.POINTER(ctypes.c_double)))
        return np.ctypeslib.as_array(rows[0], (n, 3)) if n else np.zeros((0, 3))

    def set_hydrodynamics(self, forces, torques) -> None:
        """Hydrodynamic force (N) and torque (N m) per local atom, rows in local order.

        Shapes (nlocal, 3).  They are added to each atom on every following DEM step
        until set again.  The arrays are re-extracted on each call (LIGGGHTS may
        reallocate them).
        """
        n = self.nlocal
        f = np.asarray(forces, dtype=float)
        t = np.asarray(torques, dtype=float)
        for arr, what in ((f, "forces"), (t, "torques")):
            if arr.shape != (n, 3):
                raise LiggghtsInputError(
                    f"hydrodynamic {what} must have shape (nlocal, 3) = ({n}, 3), got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise LiggghtsInputError(f"hydrodynamic {what} contain NaN or inf")
        self._hydro_array(HYDRO_FORCE_ARRAY)[:] = f
        self._hydro_array(HYDRO_TORQUE_ARRAY)[:] = t

    def set_hydrodynamics_by_id(self, ids, forces, torques, missing: str = "raise") -> None:
        """Hydrodynamic force/torque by atom ID: rows of ``forces``, ``torques`` (k, 3) go
        to the atoms ``ids`` (k,).

        Atoms not listed get zero.  ``missing='ignore'`` skips IDs not owned by this
        rank (for MPI runs that pass the global set); ``'raise'`` rejects them.
        """
        ids = np.asarray(ids).reshape(-1)
        f = np.asarray(forces, dtype=float).reshape(len(ids), 3)
        t = np.asarray(torques, dtype=float).reshape(len(ids), 3)
        idx = self.local_index(ids)
        absent = idx < 0
        if absent.any() and missing == "raise":
            raise LiggghtsInputError(
                f"atom IDs not owned by this rank: {ids[absent][:10].tolist()} "
                "(use missing='ignore' in MPI runs)"
            )
        n = self.nlocal
        full_f, full_t = np.zeros((n, 3)), np.zeros((n, 3))
        full_f[idx[~absent]] = f[~absent]
        full_t[idx[~absent]] = t[~absent]
        self.set_hydrodynamics(full_f, full_t)

    # ----------------------------------------------------------------- mesh walls

    def add_mesh_wall(self, wall_id: str, stl_path, material, servo: dict | None = None) -> None:
        """A mesh wall of ``material.wall_type`` that touches all particles and reports its force.

        Sends ``fix wall_id all mesh/surface/stress file stl_path type T`` (or
        ``mesh/surface/stress/servo`` with ``servo=dict(com=(x, y, z), axis=(ax, ay, az),
        target=F, vel_max=v, kp=..., ki=0, kd=0)``, see :meth:`set_servo_target`), then
        (re)defines the one ``fix mesh_walls all wall/gran <material.wall_model()> mesh
        n_meshes K meshes ... <material.model_keywords()>`` over all mesh walls (this
        LIGGGHTS allows a single mesh wall/gran fix; redefining it drops the wall contact
        history, so add all walls before the first run).  ``material`` is a
        :class:`coupler.materials.ContactMaterial` whose commands were already sent.
        Read the force with :meth:`wall_force`, move the wall with :meth:`move_wall`.
        """
        p = Path(stl_path)
        if not p.is_file():
            raise LiggghtsInputError(f"STL file for wall {wall_id!r} not found: {p}")
        for attr in ("wall_type", "wall_model", "model_keywords"):
            if not hasattr(material, attr):
                raise LiggghtsInputError(
                    f"material must be a coupler.materials.ContactMaterial (no {attr!r})"
                )
        if wall_id in self._walls:
            raise LiggghtsInputError(f"mesh wall {wall_id!r} exists already")
        if self._walls and self._wall_material != material:
            raise LiggghtsInputError(
                "all mesh walls share one wall/gran fix: use the same material"
            )
        wall_type = int(material.wall_type)
        if servo is None:
            self.command(f"fix {wall_id} all mesh/surface/stress file {p} type {wall_type}")
        else:
            self.command(self._servo_fix(wall_id, p, wall_type, **servo))
        if self._walls:
            self.command(f"unfix {WALL_GRAN_FIX}")
        self._walls.append(wall_id)
        self._wall_material = material
        self.command(
            f"fix {WALL_GRAN_FIX} all wall/gran {material.wall_model()} mesh "
            f"n_meshes {len(self._walls)} meshes {' '.join(self._walls)} "
            f"{material.model_keywords()}"
        )

    def _servo_fix(
        self, wall_id, path, atom_type, com, axis, target, vel_max, kp=1.0, ki=0.0, kd=0.0
    ) -> str:
        cx, cy, cz = _vec3(com, "servo com")
        ax, ay, az = _vec3(axis, "servo axis")
        if not (math.isfinite(target) and target != 0):
            raise LiggghtsInputError(
                "servo target force must be finite and non-zero (LIGGGHTS rejects 0)"
            )
        if not vel_max > 0:
            raise LiggghtsInputError("servo vel_max must be > 0 (and < skin / (2 dt))")
        self._servos[wall_id] = wall_id
        return (
            f"fix {wall_id} all mesh/surface/stress/servo file {path} type {int(atom_type)} "
            f"com {_fmt(cx)} {_fmt(cy)} {_fmt(cz)} ctrlPV force "
            f"axis {_fmt(ax)} {_fmt(ay)} {_fmt(az)} target_val {_fmt(target)} "
            f"vel_max {_fmt(vel_max)} kp {_fmt(kp)} ki {_fmt(ki)} kd {_fmt(kd)}"
        )

    def set_servo_target(self, wall_id: str, force: float) -> None:
        """New target force (N, along the servo axis; sign as in LIGGGHTS' ``target_val``).

        Sends ``fix_modify wall_id servo/target_val F``, which takes effect at the next
        step without a setup, so it can change between any two :meth:`run` calls (e.g.
        every coupling step with the fluid force on the platen).  It resets the PID
        integral.  Non-zero only (LIGGGHTS rejects a zero target).  An equal-style
        variable as ``target_val`` would also be read every step, but redefining it
        needs a setup in this build (see :meth:`set_variable`).
        """
        if wall_id not in self._servos:
            raise LiggghtsInputError(
                f"{wall_id!r} is not a servo wall made by add_mesh_wall(servo=...)"
            )
        if not (math.isfinite(force) and force != 0):
            raise LiggghtsInputError(
                "servo target force must be finite and non-zero (LIGGGHTS rejects 0)"
            )
        self.command(f"fix_modify {wall_id} servo/target_val {_fmt(force)}")

    def wall_force(self, wall_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(force(3) N, torque(3) N m) that the particles exert on mesh wall ``wall_id``."""
        vec = self.fix_vector(wall_id, 6)
        return vec[:3], vec[3:6]

    def move_wall(self, wall_id: str, velocity) -> None:
        """Move wall ``wall_id`` at constant ``velocity`` (m/s, 3 numbers) from the next step on.

        The first call defines ``fix wall_id_move all move/mesh mesh wall_id
        linear/variable v_wall_id_vx v_wall_id_vy v_wall_id_vz``; later calls redefine
        the three equal-style variables, after which the next :meth:`run` sets up once
        (``run 0``; see :meth:`set_variable` for why).  Not for servo walls (LIGGGHTS
        forbids ``move/mesh`` on a servo mesh).
        """
        vx, vy, vz = _vec3(velocity, "wall velocity")
        if wall_id in self._servos:
            raise LiggghtsInputError(
                f"{wall_id!r} is a servo wall; LIGGGHTS cannot also move it with move/mesh"
            )
        names = [f"{wall_id}_v{a}" for a in "xyz"]
        for name, value in zip(names, (vx, vy, vz), strict=True):
            self.set_variable(name, value)
        if wall_id not in self._moving:
            self.command(
                f"fix {wall_id}_move all move/mesh mesh {wall_id} linear/variable "
                + " ".join(f"v_{n}" for n in names)
            )
            self._moving[wall_id] = f"{wall_id}_move"


def write_platen_stl(
    path, normal_axis: str, position: float, span, z_range, element_size: float | None = None
) -> Path:
    """Write an ASCII STL of a flat rectangular platen and return its path.

    ``normal_axis`` 'x' or 'y': the platen lies in the plane ``normal_axis = position``
    (m); ``span`` (lo, hi) is its extent along the other in-plane axis (y for an
    x-platen, x for a y-platen); ``z_range`` (lo, hi) its extent along z, normally the
    periodic z extent of the box.  The rectangle is tiled with squares of about
    ``element_size`` (default: the z extent), two triangles each: LIGGGHTS fails on a
    periodic box when a triangle is much larger than the box (assertion in
    region_neighbor_list_I.h).  LIGGGHTS also rejects a mesh whose node coordinates
    span less than 1e-4 (m in SI) in total, so small platens are refused here.
    """
    if normal_axis not in ("x", "y"):
        raise LiggghtsInputError(f"normal_axis must be 'x' or 'y', got {normal_axis!r}")
    a0, a1 = (float(v) for v in span)
    z0, z1 = (float(v) for v in z_range)
    if not (a1 > a0 and z1 > z0 and math.isfinite(position)):
        raise LiggghtsInputError(
            f"platen needs span lo < hi and z lo < hi, got span={span}, z={z_range}"
        )
    coords = [position, a0, a1, z0, z1]
    if max(coords) - min(coords) < MESH_MIN_SPAN:
        raise LiggghtsInputError(
            f"LIGGGHTS rejects meshes whose coordinates span < {MESH_MIN_SPAN:g} "
            f"(here {max(coords) - min(coords):.3g}); make the platen longer (span) or place "
            "the specimen away from the origin"
        )
    size = float(element_size) if element_size else (z1 - z0)
    na = max(1, int(math.ceil((a1 - a0) / size - 1e-9)))
    nz = max(1, int(math.ceil((z1 - z0) / size - 1e-9)))
    av = np.linspace(a0, a1, na + 1)
    zv = np.linspace(z0, z1, nz + 1)

    def point(a, z):
        return (position, a, z) if normal_axis == "x" else (a, position, z)

    normal = (1.0, 0.0, 0.0) if normal_axis == "x" else (0.0, 1.0, 0.0)
    lines = ["solid platen"]
    for i in range(na):
        for k in range(nz):
            c = [
                point(av[i], zv[k]),
                point(av[i + 1], zv[k]),
                point(av[i + 1], zv[k + 1]),
                point(av[i], zv[k + 1]),
            ]
            for tri in ((c[0], c[1], c[2]), (c[0], c[2], c[3])):
                lines.append("  facet normal {:.9e} {:.9e} {:.9e}".format(*normal))
                lines.append("    outer loop")
                for v in tri:
                    lines.append("      vertex {:.15e} {:.15e} {:.15e}".format(*v))
                lines.append("    endloop")
                lines.append("  endfacet")
    lines.append("endsolid platen")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    # written under a per-process name and renamed: the MPI ranks of one run all write the
    # same file, and none may read another's half-written one
    tmp = out.with_name(f"{out.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, out)
    return out
