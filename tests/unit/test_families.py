"""How every view draws estimates: each in one family, a value only where valid, the
stretches where it was not, and the monitor's window of what it draws, bounded."""

import numpy as np
import pytest

from railobs.families import drawable, families_of, stretches
from railobs_gateway.cli.monitor import WINDOW_SAMPLES, EstimateWindow, Seen
from railobs_gateway.payload import EstimateSample

AXLES_EKF = (
    "vehicle_speed_mps", "reference_speed_mps", "mass_kg", "accelerometer_bias_mps2",
    "omega_axle1_radps", "slip_velocity_axle1_mps", "creep_force_axle1_n", "mu_axle1",
    "adhesion_axle1", "radius_correction_axle1", "something_new",
)  # fmt: skip


def test_every_estimate_is_drawn_in_exactly_one_panel() -> None:
    groups = families_of(AXLES_EKF)
    drawn = [name for _, members in groups for name in members]
    assert sorted(drawn) == sorted(AXLES_EKF)
    titles = {name: family.title for family, members in groups for name in members}
    assert titles["mu_axle1"] == titles["adhesion_axle1"]  # the friction and its lower bound
    assert titles["vehicle_speed_mps"] == titles["slip_velocity_axle1_mps"]
    assert titles["something_new"] == "something_new"  # no family: a panel of its own


def test_a_value_is_drawn_only_where_valid_and_its_gaps_are_the_not_valid_stretches() -> None:
    t = np.arange(8.0)
    value = np.array([1.0, 2.0, np.nan, 4.0, 5.0, 6.0, 7.0, 8.0])
    valid = np.array([True, True, True, False, False, True, True, False])
    shown = drawable(t, value, np.full(8, 0.5), valid)
    assert np.isnan(shown.line[[2, 3, 4, 7]]).all()  # a NaN is not valid, whatever its flag
    assert shown.line[[0, 1, 5, 6]].tolist() == [1.0, 2.0, 6.0, 7.0]
    assert shown.high[0] - shown.low[0] == pytest.approx(2.0)  # +-2 sigma
    assert shown.not_valid == [(2.0, 5.0), (7.0, 7.0)]
    assert stretches(t, np.zeros(8, bool)) == []


def _sample(seq: int) -> EstimateSample:
    return EstimateSample(
        t_s=seq * 0.02, seq=seq, observer="ekf-pe", health=0, names=("v", "mu"),
        values=[float(seq), 0.1], valid=[True, seq % 2 == 0], std=[0.1, 0.01],
        units={"v": "m/s", "mu": "1"},
    )  # fmt: skip


def test_the_monitor_keeps_no_window_unless_it_will_plot_and_then_a_bounded_one() -> None:
    assert Seen().windows is None
    window = EstimateWindow(("v", "mu"))
    for seq in range(1, WINDOW_SAMPLES + 101):
        window.add(_sample(seq).payload())
    rows = window.ordered()
    assert rows.shape == (WINDOW_SAMPLES, 7)
    assert rows[0, 1] == 101.0 and rows[-1, 1] == WINDOW_SAMPLES + 100.0  # oldest first
    assert np.isnan(rows[0, 2]) and rows[1, 2] == 0.1  # an invalid value is null: NaN
    assert rows[0, 6] == 0.0 and rows[1, 6] == 1.0
