"""The monitor's terminal view: each friction and the vehicle speed with its sigma; what it
refuses to draw."""

import json

import pytest

from railobs_gateway.cli.monitor import render
from railobs_gateway.counters import Counters
from railobs_gateway.payload import (
    SCHEMA_VERSION,
    EstimatePayload,
    LoopStatus,
    PayloadError,
    StatusPayload,
    decode,
    encode,
)

BASE = "railobs/rig/gear1"
ESTIMATE = EstimatePayload(
    version=SCHEMA_VERSION,
    t_s=1.0,
    seq=1,
    observer="ekf-pe",
    health=64,
    values={"mu_lr": None, "mu_ll": 0.3, "reference_speed_mps": 1.0},
    valid={"mu_lr": False, "mu_ll": True, "reference_speed_mps": True},
    std={"mu_lr": 0.08, "mu_ll": 0.012, "reference_speed_mps": 0.004},
    units={"mu_lr": "1", "mu_ll": "1", "reference_speed_mps": "m/s"},
)
STATUS = StatusPayload(
    version=SCHEMA_VERSION, t_s=1.0, seq=1, primary="ekf-pe", observers=["ekf-pe"], health={},
    stale_inputs=["RigRoller"], foreign_sender=False, kernel_drops=False, input_conflicts=[],
    implausible_inputs=[], loop=LoopStatus(rate_hz=1000.0, overruns=2, last_lateness_us=40.0),
    counters=Counters().payload(),
)  # fmt: skip


def test_the_view_shows_each_friction_with_its_sigma_and_the_unobservable_as_such() -> None:
    view = render({f"{BASE}/status": STATUS, f"{BASE}/est/ekf-pe": ESTIMATE})
    assert "v 1.000±0.004 m/s" in view
    assert "mu (- not observable): -±0.080  0.300±0.012" in view
    assert "stale RigRoller  overruns 2  lateness 40 us" in view


def test_the_view_counts_each_gateways_lost_samples_when_told_them() -> None:
    view = render({f"{BASE}/status": STATUS}, lost={BASE: 3})
    assert view.endswith("Zenoh 0  lost 3")
    assert "lost" not in render({f"{BASE}/status": STATUS})


def test_the_view_shows_each_wheels_learnt_radius_in_percent_and_the_unlearnt_as_such() -> None:
    radii = EstimatePayload(
        version=SCHEMA_VERSION,
        t_s=1.0,
        seq=1,
        observer="ekf-mu",
        health=0,
        values={"radius_correction_lr": -0.0079, "radius_correction_ll": None},
        valid={"radius_correction_lr": True, "radius_correction_ll": False},
        std={"radius_correction_lr": 0.00016, "radius_correction_ll": 0.005},
        units={"radius_correction_lr": "1", "radius_correction_ll": "1"},
    )
    view = render({f"{BASE}/status": STATUS, f"{BASE}/est/ekf-mu": radii})
    assert "wheel radius off the model's, % (- not learnt): -0.79±0.02  -±0.50" in view


def test_a_payload_goes_through_the_schema_unchanged() -> None:
    assert decode(f"{BASE}/est/ekf-pe", encode(ESTIMATE)) == ESTIMATE
    assert decode(f"{BASE}/status", encode(STATUS)) == STATUS
    assert decode(f"{BASE}/elsewhere", encode(STATUS)) is None  # not a gateway's key


def _estimate_with(**fields: object) -> bytes:
    raw = json.loads(encode(ESTIMATE))
    raw.update(fields)
    return json.dumps(raw).encode()


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (_estimate_with(std={"mu_lr": "small"}), "Expected `float | null`"),
        (_estimate_with(version=SCHEMA_VERSION + 1), "schema version"),
        (_estimate_with(t_s=None), "Expected `float`"),
        (b'{"version": 1, "t_s": 1.0}', "missing required field"),
        (b"\xff{", "JSON"),
        (encode(ESTIMATE).replace(b'"t_s":1.0', b'"t_s":1e400'), "out of range"),
    ],
)
def test_a_payload_the_schema_does_not_allow_is_refused_with_its_reason(
    data: bytes, reason: str
) -> None:
    with pytest.raises(PayloadError, match=reason):
        decode(f"{BASE}/est/ekf-pe", data)
