"""The package's kernels cache in a directory keyed by its sources: an edit of any module (which
numba's own check, by the kernel's file alone, misses in the kernels that compile it in) gives a
fresh cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import armservo._numba_cache as cache_mod


def test_the_digest_follows_every_source_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                              ) -> None:
    (tmp_path / "laws").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "laws" / "b.py").write_text("y = 2\n")
    monkeypatch.setattr(cache_mod, "_PACKAGE", tmp_path)
    first = cache_mod.source_digest()
    assert first == cache_mod.source_digest() and len(first) == 16
    (tmp_path / "laws" / "b.py").write_text("y = 3\n")
    second = cache_mod.source_digest()
    assert second != first
    (tmp_path / "c.py").write_text("")
    assert cache_mod.source_digest() not in (first, second)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert cache_mod.cache_dir() == tmp_path / "cache" / "armservo" / \
        f"numba-{cache_mod.source_digest()}"


_PROBE = """
import json, numba
import armservo
from armservo.qp import interaction_cost_into
from armservo._numba_cache import cache_dir
print(json.dumps({"path": interaction_cost_into._cache._cache_path, "dir": str(cache_dir()),
                  "config": numba.config.CACHE_DIR}))
"""


def _probe(env: dict[str, str]) -> dict[str, str]:
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                         check=True, timeout=120)
    result: dict[str, str] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def test_kernels_cache_under_the_source_keyed_directory(tmp_path: Path) -> None:
    """In a fresh process the package's kernels cache in ``cache_dir()``, and numba's setting is
    left as it was for other packages; ``NUMBA_CACHE_DIR`` is the user's choice and wins."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    got = _probe(env)
    assert got["dir"].startswith(str(tmp_path / "xdg" / "armservo" / "numba-"))
    assert got["path"].startswith(got["dir"]) and got["config"] == ""
    mine = tmp_path / "mine"
    got = _probe(env | {"NUMBA_CACHE_DIR": str(mine)})
    assert got["path"].startswith(str(mine)) and got["config"] == str(mine)


def test_only_the_most_recently_used_cache_directories_are_kept(tmp_path: Path) -> None:
    for i in range(7):
        d = tmp_path / f"numba-{i:016x}"
        d.mkdir()
        (d / "index.nbi").write_text("")
        os.utime(d, (1000.0 + i, 1000.0 + i))
    (tmp_path / "other").mkdir()
    cache_mod.prune(tmp_path, kept=4)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["numba-0000000000000003", "numba-0000000000000004", "numba-0000000000000005",
                    "numba-0000000000000006", "other"]
