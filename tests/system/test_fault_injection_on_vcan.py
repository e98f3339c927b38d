"""The fault-injection test (``tests/integration/test_fault_injection.py``) on real
SocketCAN: rig, gateway and the adversarial node as processes on vcan0, in the VM at its
pace. The same attacks, judged by the same tests, collected here against this bus."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from bus_tools import IN_VM

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))

import test_fault_injection as attacks
from test_fault_injection import (  # noqa: F401  (collected here, on vcan0)
    test_each_attack_is_refused_or_flagged_under_its_reason,
    test_every_frame_sent_is_received_and_counted,
    test_every_process_ends_cleanly,
    test_no_valid_estimate_is_far_beyond_its_sigma_from_the_offline_truth,
    test_no_valid_estimate_leaves_the_reach_of_what_the_rig_measured,
    test_the_recorder_heard_every_frame_of_the_rig,
)

SPEED = 0.1 if IN_VM else 1.0
"""Plant seconds per wall second (the VM keeps a tenth), for the rig and the gateway."""
SIMULATED_S = 4.0
"""The attacks take ~7 s of wall time, 0.7 s of the rig's at the VM's pace: 4 s of paper 1
leaves the gateway ~3 s to be judged after them (40 s in the VM)."""


@pytest.fixture(scope="module")
def attacked(tmp_path_factory: pytest.TempPathFactory) -> dict:  # type: ignore[type-arg]
    return attacks.run_attacks(
        tmp_path_factory.mktemp("attack-vcan"),
        [],
        'interface = "socketcan"\nchannel = "vcan0"\n',
        f"rate_hz = {500.0 * SPEED}\ntime_scale = {SPEED}\n",  # 500 Hz of the plant's
        ["socketcan", "vcan0", str(SPEED)],
        SIMULATED_S,
    )
