"""A real-time host's settings: off by default, and each one the host refuses a named error."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from railobs_gateway import realtime
from railobs_gateway.config import RealtimeSettings, load_config
from railobs_gateway.errors import StartError


def test_by_default_nothing_is_applied() -> None:
    assert load_config(None, environment={}).realtime == RealtimeSettings()
    assert realtime.apply(RealtimeSettings()) == []


def test_the_settings_are_read_and_checked_from_the_config(tmp_path: Path) -> None:
    path = tmp_path / "gateway.toml"
    path.write_text("[realtime]\npriority = 50\ncpus = [0]\nlock_memory = true\n", "utf-8")
    assert load_config(path, environment={}).realtime == RealtimeSettings(50, (0,), True)
    path.write_text("[realtime]\npriority = 100\n", "utf-8")
    with pytest.raises(ValueError, match=r"realtime\.priority"):
        load_config(path, environment={})


def test_a_cpu_the_host_lacks_is_named_with_the_ones_it_has() -> None:
    allowed = os.sched_getaffinity(0)
    with pytest.raises(StartError, match=r"realtime\.cpus = \[4095\]: .*may run on CPUs"):
        realtime.apply(RealtimeSettings(cpus=(4095,)))
    assert os.sched_getaffinity(0) == allowed  # left as it was


def test_a_priority_the_host_refuses_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: object) -> None:
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.raises(StartError, match=r"realtime\.priority = 50: SCHED_FIFO is not allowed"):
        realtime.apply(RealtimeSettings(priority=50))


def test_memory_that_cannot_be_locked_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(realtime, "_mlockall", lambda: errno.ENOMEM)
    with pytest.raises(StartError, match=r"realtime\.lock_memory: mlockall failed: .*LimitMEMLOCK"):
        realtime.apply(RealtimeSettings(lock_memory=True))
