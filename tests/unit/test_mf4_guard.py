"""Without the optional asammdf, an MDF4 file asked for is a clear error, not a crash."""

from __future__ import annotations

import sys
from pathlib import Path

import can.io.mf4
import numpy as np
import pytest

from railobs.logcheck import LogError, checked_frames
from railobs_gateway.mf4_estimates import Mf4UnavailableError, write_estimates_mf4


def test_writing_estimates_without_asammdf_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "asammdf", None)  # the import then fails
    with pytest.raises(Mf4UnavailableError, match=r"python-can\[mf4\]"):
        write_estimates_mf4(
            tmp_path / "e.mf4", "ekf-mu", ["omega_lr_radps"], ["rad/s"], np.zeros(2),
            np.zeros((2, 1)), np.ones((2, 1), dtype=bool), np.zeros((2, 1)),
        )  # fmt: skip


def test_reading_an_mf4_log_without_asammdf_is_a_log_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(can.io.mf4, "asammdf", None)  # python-can's own check
    path = tmp_path / "rig.mf4"
    path.write_bytes(b"MDF     4.10    ")
    with pytest.raises(LogError, match="mf4"):
        list(checked_frames(lambda: can.LogReader(path), path))
