"""System tests need a real vcan0: ``make test`` runs them through ``tests/system/vm/run.sh``,
natively where the kernel has vcan, else in the project's qemu VM."""

from __future__ import annotations

import socket

import pytest


def _has_vcan0() -> bool:
    try:
        with socket.socket(socket.PF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as probe:
            probe.bind(("vcan0",))
    except OSError:
        return False
    return True


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if _has_vcan0():
        return
    skip = pytest.mark.skip(reason="no vcan0 here: run them with tests/system/vm/run.sh")
    for item in items:
        if "tests/system" in str(item.fspath):
            item.add_marker(skip)
