"""numba's on-disk cache of the package's kernels, keyed by the package's sources.

numba revalidates a cached kernel against the timestamp of its own source file only, while a
kernel compiles in the kernels it calls from other modules: after an edit of those (an upgrade,
a ``git pull``) the caller's cached machine code would still hold the old ones, silently. The
kernels are therefore cached in a directory named by a digest of every source file of the
package, ``~/.cache/armservo/numba-<digest>`` (``$XDG_CACHE_HOME`` if set): any change of any
module compiles everything afresh, once. The :data:`KEPT` most recently used of those
directories are kept (7 MB each), the others removed. Set ``NUMBA_CACHE_DIR`` to choose the
place yourself (the staleness above is then yours to mind).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numba

_PACKAGE = Path(__file__).resolve().parent
_CONFIG: Any = numba.config  # (its settings are set at import: no attributes for mypy)

#: Cache directories kept: the current one and the most recently used others (other versions of
#: the package, or other checkouts, in use side by side).
KEPT = 4


def source_digest() -> str:
    """A digest (16 hex digits) of the package's Python sources, names and contents."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where the package's kernels are cached (see the module docstring)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "armservo" / f"numba-{source_digest()}"


@contextlib.contextmanager
def source_keyed_cache() -> Iterator[None]:
    """Within: kernels decorated with ``cache=True`` cache in :func:`cache_dir` (numba picks a
    kernel's cache place when it is decorated, so this wraps the package's imports), unless
    ``NUMBA_CACHE_DIR`` is set or that directory cannot be made (numba's default then: beside
    the modules). numba's setting is restored after, for other packages' kernels."""
    saved = _CONFIG.CACHE_DIR
    if not saved:
        try:
            path = cache_dir()
            path.mkdir(parents=True, exist_ok=True)
            os.utime(path)  # (used now: the most recent)
            _CONFIG.CACHE_DIR = str(path)
            prune(path.parent)
        except OSError:
            pass
    try:
        yield
    finally:
        _CONFIG.CACHE_DIR = saved


def prune(parent: Path, kept: int = KEPT) -> None:
    """Remove the ``numba-*`` directories of ``parent`` but the ``kept`` most recently used
    (a process of another version using one removed recompiles its kernels, nothing worse)."""
    dirs = sorted(parent.glob("numba-*"), key=lambda d: d.stat().st_mtime, reverse=True)
    for old in dirs[kept:]:
        shutil.rmtree(old, ignore_errors=True)
