"""Plumbing shared by the evaluation commands (compare, sweep, bench): JSON, worker pools,
output folders."""

from __future__ import annotations

import math
import multiprocessing
import multiprocessing.context
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def json_safe(x: Any) -> Any:
    """``x`` with numpy scalars as Python numbers and non-finite floats as None (JSON null)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def mp_context() -> multiprocessing.context.BaseContext:
    """Start method of the workers: ``fork`` on Linux (starts in milliseconds and works from
    scripts without an ``if __name__ == "__main__"`` guard), the platform default elsewhere
    (``spawn``: the calling script needs that guard)."""
    if sys.platform.startswith("linux"):
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context()


def check_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    """Create ``out_dir`` if needed and check it is writable, before any long run."""
    d = Path(out_dir)
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".armservo-write-test-"):
            pass
    except OSError as exc:
        raise OSError(f"cannot write to output folder {str(d)!r}: {exc.strerror or exc}") from exc
    return d
