"""The one place numba is configured and imported (import this module, never numba itself).

The kernel is compiled in nopython mode with numba's on-disk cache. The cache must live where the
user may write, not beside the installed sources (an install may be read-only): unless
``NUMBA_CACHE_DIR`` is set, it is ``src-<digest>`` in :func:`user_cache_dir` ``("numba")``
(``$XDG_CACHE_HOME/clutch_rig/numba``, default ``~/.cache/clutch_rig/numba``, or a per-user
directory under the system temporary directory when that cannot be created), the digest that
of the compiled modules' sources (:data:`COMPILED_SOURCES`). A cache directory
is *private* (:func:`private_dir`: owned by this user, neither group- nor other-writable; the
directories this module creates are 0o700): what is read back from it is trusted (numba loads
its pickled index, the converter store its tables). The temporary fallback
``/tmp/clutch_rig-<name>-<uid>`` has a predictable name, so another user may have made it
first: one that is not private is not used; with no private directory at all, numba compiles
into a fresh private temporary directory of this process (compiled again by the next process).
``NUMBA_DISABLE_JIT=1`` runs the same kernel source interpreted (coverage, debugging).
"""

from __future__ import annotations

import hashlib
import os
import stat
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["CACHE_DIR", "COMPILED_SOURCES", "jit", "jit_enabled", "make_private_dir", "private",
           "private_dir", "source_digest", "user_cache_dir"]


def private(st: os.stat_result) -> bool:
    """Whether what ``st`` describes is owned by this process' user and writable by no one else
    (neither group- nor other-writable)."""
    owner = os.getuid() if hasattr(os, "getuid") else st.st_uid
    return st.st_uid == owner and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def private_dir(path: Path) -> bool:
    """Whether ``path`` is a directory (a link to one counts as its target) that is
    :func:`private`."""
    try:
        st = os.stat(path)
    except OSError:
        return False
    return stat.S_ISDIR(st.st_mode) and private(st)


def make_private_dir(path: Path, levels: int = 1) -> None:
    """Create ``path`` (its last ``levels`` components 0o700, the parents as usual) unless it
    exists; raises OSError when it cannot be created or is not :func:`private_dir`."""
    tail = [path, *path.parents][:levels][::-1]
    tail[0].parent.mkdir(parents=True, exist_ok=True)
    for p in tail:
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:
            pass
    if not private_dir(path):
        raise OSError(f"{path}: not a directory of this user that only it may write")


def _usable(path: Path, levels: int) -> bool:
    try:
        make_private_dir(path, levels)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
            pass
    except OSError:
        return False
    return True


def user_cache_dir(name: str) -> Path:
    """The per-user cache directory ``name`` of clutch_rig, created 0o700 and
    :func:`private_dir`: ``$XDG_CACHE_HOME/clutch_rig/<name>`` (default
    ``~/.cache/clutch_rig/<name>``), or ``clutch_rig-<name>-<uid>`` in the system temporary
    directory when that cannot be written. Raises OSError when neither is a private directory
    this user can write (e.g. the temporary one was made by another user first)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    path = Path(base) / "clutch_rig" / name
    if not _usable(path, 2):
        uid = os.getuid() if hasattr(os, "getuid") else os.getpid()
        path = Path(tempfile.gettempdir()) / f"clutch_rig-{name}-{uid}"
        if not _usable(path, 1):
            raise OSError(f"no private cache directory for {name}: {path} is not one")
    return path


#: The package's modules (paths under the package directory) that define compiled functions,
#: and the package's modules these import. numba's on-disk cache checks only the source file
#: of a function itself, but compiled code also freezes the values of the globals it reads
#: from other modules (ksnap's reads of the kernel's layout slots, ``kernel.O_T`` ...): after
#: an upgrade that moved a slot, a cached ksnap would read the wrong entries. So the cache
#: directory is named after these sources together (:func:`source_digest`): any change to
#: one of them compiles everything again, into a fresh directory. The list is checked
#: against the imports (tests/physics/test_jit_cache.py).
COMPILED_SOURCES = (
    "assembly.py", "atlas/trace.py", "bench/jit_timing.py", "engine.py", "errors.py",
    "metrics.py", "physics/events.py", "physics/expm.py", "physics/input_plan.py",
    "physics/jit.py", "physics/kernel.py", "physics/ksnap.py", "physics/recording.py",
    "physics/snapshot.py", "physics/stepmats.py", "result.py", "rig/cdr_write.py",
    "rig/frame.py", "state.py",
)


def source_digest(root: Path) -> str:
    """16 hex digits of SHA-256 over the names and contents of :data:`COMPILED_SOURCES` under
    the package directory ``root`` (a missing file counts as such)."""
    h = hashlib.sha256()
    for rel in COMPILED_SOURCES:
        h.update(rel.encode() + b"\0")
        try:
            h.update((root / rel).read_bytes())
        except OSError:
            h.update(b"\1missing")
        h.update(b"\0")
    return h.hexdigest()[:16]


#: the environment variable that names the cache directory this module chose (see _cache_dir)
CHOSEN_ENV = "CLUTCH_RIG_NUMBA_CACHE"


def _cache_dir() -> str:
    """``$NUMBA_CACHE_DIR`` when the user (or a bench, a test) gave it; else ``src-<digest>``
    of this copy's sources in the per-user cache. The choice is exported (numba reads
    ``NUMBA_CACHE_DIR`` again whenever its environment changes), and named in
    :data:`CHOSEN_ENV` too: a child process inherits both, and one that finds
    ``NUMBA_CACHE_DIR`` still equal to what a parent chose computes its own digest (its
    sources may be another copy: the tests import the source tree, the nodes they start the
    installed package)."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given and given != os.environ.get(CHOSEN_ENV):
        return given
    version = "src-" + source_digest(Path(__file__).resolve().parent.parent)
    try:
        path = user_cache_dir("numba") / version
        make_private_dir(path)
    except OSError:  # compiled again in every process, but never loaded from a shared place
        return tempfile.mkdtemp(prefix="clutch_rig-numba-")
    return str(path)


CACHE_DIR = _cache_dir()
if os.environ.get("NUMBA_CACHE_DIR") != CACHE_DIR:
    os.environ[CHOSEN_ENV] = CACHE_DIR
os.environ["NUMBA_CACHE_DIR"] = CACHE_DIR
_already = "numba" in sys.modules
# numba imports ``coverage`` when it is installed (the development venv has it), only to report
# compiled lines to a coverage session that is running: ~70-100 ms of every process' start. A
# session runs only if coverage was imported before (``coverage run``, pytest-cov); otherwise
# numba is imported as if coverage were absent (a ``None`` in sys.modules makes that import
# fail), and ``import coverage`` works as usual afterwards.
_hide_coverage = not _already and "coverage" not in sys.modules
if _hide_coverage:
    sys.modules["coverage"] = None  # type: ignore[assignment]
try:
    import numba
finally:
    if _hide_coverage:
        del sys.modules["coverage"]

if _already:  # numba read its configuration before we could set the variable
    numba.config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]


def jit_enabled() -> bool:
    return not numba.config.DISABLE_JIT  # type: ignore[attr-defined]


def jit(nogil: bool = False, inline: bool = False, refcount: bool = True):
    """``numba.njit`` as the kernel uses it: nopython, cached, numpy error model (a division by
    zero gives inf / NaN as in numpy; the divergence guard reports it), optionally without the
    GIL. ``inline``: inlined into jitted callers at numba's IR level -- a call between compiled
    functions passes every array argument as an unpacked struct, which cost more than the
    arithmetic of the step's small functions (measured: ~0.15 us per call with six arrays).

    ``refcount=False``: compiled without numba's reference counting of arrays (its runtime,
    NRT). Every slice and every array argument otherwise costs an atomic increment and
    decrement of the parent's count; in the stepping kernel these were more than half of the
    compiled time of a 13-DOF step (perf: 34 % of all samples of a shift loop in
    ``NRT_incref``/``NRT_decref``, 60 % in compiled code). Such a function must not allocate an
    array (np.empty & co. do not compile then) nor return one; its slices are plain views of
    arrays the Python caller owns for the duration of the call. The arithmetic is unchanged."""
    opts: dict[str, Any] = {"cache": True, "nogil": nogil, "error_model": "numpy",
                            "inline": "always" if inline else "never"}
    if not refcount:
        opts["_nrt"] = False  # numba's option of its runtime (not in its type stubs)
    return numba.njit(**opts)
