"""The monitor's terminal view: each friction and the vehicle speed with its sigma."""

from railobs_gateway.monitor import render, well_formed

BASE = "railobs/rig/gear1"


def test_the_view_shows_each_friction_with_its_sigma_and_the_unobservable_as_such() -> None:
    estimate = {
        "t_s": 1.0,
        "observer": "ekf-pe",
        "health": 64,
        "values": {"mu_lr": None, "mu_ll": 0.3, "reference_speed_mps": 1.0},
        "std": {"mu_lr": 0.08, "mu_ll": 0.012, "reference_speed_mps": 0.004},
    }
    status = {"primary": "ekf-pe", "stale_inputs": [], "counters": {}, "loop": {}}
    assert well_formed(f"{BASE}/est/ekf-pe", estimate)
    view = render({f"{BASE}/status": status, f"{BASE}/est/ekf-pe": estimate})
    assert "v 1.000±0.004 m/s" in view
    assert "mu (- not observable): -±0.080  0.300±0.012" in view


def test_a_sample_whose_sigma_is_not_a_number_is_malformed() -> None:
    estimate = {"t_s": 1.0, "observer": "x", "values": {"mu_lr": 0.3}, "std": {"mu_lr": "small"}}
    assert not well_formed(f"{BASE}/est/x", estimate)
