"""The fault-injection test (``tests/integration/test_fault_injection.py``) on real
SocketCAN: rig, gateway and the adversarial node as processes on vcan0, in the VM at its
pace. The same attacks, judged by the same tests, collected here against this bus."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from bus_tools import IN_VM, PLUMBING_OBSERVER

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))

import test_fault_injection as attacks
from test_fault_injection import (  # noqa: F401  (collected here, on vcan0)
    test_each_attack_is_refused_or_flagged_under_its_reason,
    test_every_frame_sent_is_received_and_counted,
    test_every_process_ends_cleanly,
    test_no_valid_estimate_leaves_the_reach_of_what_the_rig_measured,
    test_the_recorder_heard_every_frame_of_the_rig,
)

SPEED = 0.05 if IN_VM else 1.0
"""Plant seconds per wall second, for the rig and the gateway. In the VM five processes share
two emulated cores: at a tenth, with the gateway's loop at 100 Hz, its receiver fell behind
its socket, and (its values dated by the kernel) nothing was valid."""
SIMULATED_S = 3.0
"""The attacks take ~7 s of wall time, 0.35 s of the rig's in the VM: 3 s of paper 1 (its
wheels' speeds valid from ~1.5 s) leave the rest to be judged (60 s in the VM)."""


@pytest.fixture(scope="module")
def attacked(tmp_path_factory: pytest.TempPathFactory) -> dict:  # type: ignore[type-arg]
    return attacks.run_attacks(
        tmp_path_factory.mktemp("attack-vcan"),
        [],
        'interface = "socketcan"\nchannel = "vcan0"\n',
        f"rate_hz = {100.0 if IN_VM else 500.0}\ntime_scale = {SPEED}\n",
        ["socketcan", "vcan0", str(SPEED)],
        SIMULATED_S,
        PLUMBING_OBSERVER,
    )


def test_what_goes_out_valid_keeps_its_sigma_and_nothing_valid_is_explained(attacked: dict) -> None:  # type: ignore[type-arg]
    """As on loopback, except that here the gateway may find nothing valid to send: five
    processes on two emulated cores can leave its receiver behind its socket, and then its
    inputs are honestly stale (one run: 156 valid estimates, the worst 2.3 sigma; in one
    under the rest of the suite's load, none). So: its estimates reach the bus; those it sent
    valid keep their sigma; and if it sent none valid, its status said which inputs were
    stale while it did."""
    estimates = [f for _, f, _ in attacked["heard"] if f == attacks.SPEED.frame_id]
    assert estimates
    errors = attacks._valid_errors(attacked)
    if errors:
        attacks.assert_within_their_sigma(errors)
    else:
        stale_bits = [status["InputStale"] for status in attacks._statuses(attacked)]
        assert stale_bits, "no GwStatus heard"
        assert any(stale_bits), "nothing went out valid, yet no input was ever flagged stale"
