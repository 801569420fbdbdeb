"""One BLAS thread for the commands and pools (armservo._blas)."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info

from armservo._blas import single_threaded_blas


def _blas_threads() -> list[int]:
    return [int(i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]


def test_single_threaded_blas_limits_and_restores() -> None:
    before = _blas_threads()
    if not before:
        pytest.skip("no BLAS library found by threadpoolctl")
    with single_threaded_blas():
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before


def test_cli_runs_its_command_with_one_blas_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    import armservo.cli as cli

    seen: list[list[int]] = []
    monkeypatch.setattr(cli, "_cmd_robots", lambda args: seen.append(_blas_threads()) or 0)
    assert cli.main(["robots"]) == 0
    assert seen and all(n == 1 for n in seen[0])
