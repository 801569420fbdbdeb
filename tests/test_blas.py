"""One BLAS thread for the commands and pools (armservo._blas)."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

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

    if not _blas_threads():
        pytest.skip("no BLAS library found by threadpoolctl")
    seen: list[list[int]] = []
    monkeypatch.setattr(cli, "_cmd_robots", lambda args: seen.append(_blas_threads()) or 0)
    with threadpool_limits(limits=2, user_api="blas"):
        assert cli.main(["robots"]) == 0
        assert max(_blas_threads()) == 2  # restored after the command
    assert seen and seen[0] and all(n == 1 for n in seen[0])
