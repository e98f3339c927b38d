"""The scenario controllers: rule-based slip/slide control and the speed limiter."""

import numpy as np
import pytest

from railobs_sim.controllers import ReadhesionController, ReadhesionSettings, SpeedLimiter
from railobs_sim.profiles import PiecewiseLinear

SETTINGS = ReadhesionSettings(
    period_s=0.01,
    slip_threshold_mps=0.15,
    slip_rate_threshold_mps2=100.0,
    cut_factor=0.5,
    min_factor=0.2,
    restore_step=0.1,
    restore_interval_s=0.03,
)
DRIVE = np.array([1.0])
BRAKE = np.array([-1.0])


def test_cuts_on_slip_down_to_the_floor_then_restores_stepwise() -> None:
    control = ReadhesionController(SETTINGS, 1)
    factors = [control.update(np.array([0.3]), DRIVE)[0] for _ in range(4)]
    assert factors == pytest.approx([0.5, 0.25, 0.2, 0.2])
    quiet = [control.update(np.array([0.05]), DRIVE)[0] for _ in range(9)]
    assert quiet == pytest.approx([0.2, 0.2, 0.3, 0.3, 0.3, 0.4, 0.4, 0.4, 0.5])


def test_only_a_slip_against_the_command_counts() -> None:
    """A braked wheel slides (negative slip); a recovering wheel's positive slip is not a slide."""
    control = ReadhesionController(SETTINGS, 1)
    assert control.update(np.array([0.3]), BRAKE)[0] == 1.0
    assert control.update(np.array([-0.3]), BRAKE)[0] == 0.5


def test_slip_rate_detects_before_the_threshold() -> None:
    settings = ReadhesionSettings(
        period_s=0.01, slip_threshold_mps=1.0, slip_rate_threshold_mps2=5.0
    )
    control = ReadhesionController(settings, 2)
    control.update(np.array([0.0, 0.0]), np.ones(2))
    factors = control.update(np.array([0.1, 0.01]), np.ones(2))  # 10 m/s^2 and 1 m/s^2
    assert factors[0] < 1.0 == factors[1]


def test_speed_limiter_fades_traction_below_the_limit_and_braking_at_standstill() -> None:
    limiter = SpeedLimiter(band_mps=0.2, max_speed_mps=5.0)
    demand = np.array([2.0, 2.0, 2.0, -1.0, -1.0])
    speed = np.array([4.0, 4.9, 5.1, 1.0, 0.05])
    np.testing.assert_allclose(limiter.scale(demand, speed), [1.0, 0.5, 0.0, 1.0, 0.25])
    assert SpeedLimiter(band_mps=0.5).scale(np.array([3.0]), np.array([100.0]))[0] == 1.0


def test_profile_steps_hold_from_the_later_breakpoint() -> None:
    profile = PiecewiseLinear.from_lists(
        (0.0, 1.0, 1.0, 2.0), (0.0, 1.0, 5.0, 6.0), source="s", key="k"
    )
    times = np.array([-1.0, 0.5, 0.999, 1.0, 1.5, 2.0, 9.0])
    expected = [0.0, 0.5, 0.999, 5.0, 5.5, 6.0, 6.0]
    assert [profile(float(t)) for t in times] == pytest.approx(expected)
    np.testing.assert_allclose(profile.sample(times), expected)
    constant = PiecewiseLinear.from_lists((3.0,), (0.4,), source="s", key="k")
    assert constant(0.0) == constant(7.0) == 0.4
    np.testing.assert_allclose(constant.sample(times), 0.4)


def test_no_slip_rate_is_taken_across_a_change_of_reference() -> None:
    """A jump between two references (the estimates and their fallback) is not a wheel
    decelerating: the period after the change takes no rate."""
    settings = ReadhesionSettings(
        period_s=0.01, slip_threshold_mps=1.0, slip_rate_threshold_mps2=5.0
    )
    control = ReadhesionController(settings, 1)
    control.update(np.array([0.0]), DRIVE)
    control.new_reference()
    assert control.update(np.array([0.1]), DRIVE)[0] == 1.0  # 10 m/s^2, but across the change
    assert control.update(np.array([0.2]), DRIVE)[0] < 1.0  # the same rate on one reference


def test_the_fallback_falls_as_fast_as_the_trusted_speed_did_when_that_was_faster() -> None:
    from railobs_sim.controllers import LimitedAxleSpeed

    fast_mps2, limit_mps2 = 1.8, 1.2
    braking = LimitedAxleSpeed(limit_mps2, braking=True)
    for k in range(100):  # two seconds of a trusted speed falling at 1.8 m/s^2
        braking.hold(0.02 * k, 20.0 - fast_mps2 * 0.02 * k)
    t_s, speed_mps = braking.last  # type: ignore[misc]
    sliding = np.array([5.0, 5.0])  # every axle far behind: the limit decides
    assert braking(t_s + 0.5, sliding) == pytest.approx(speed_mps - 0.5 * fast_mps2, abs=0.01)

    slow = LimitedAxleSpeed(limit_mps2, braking=True)
    for k in range(100):  # a trusted speed falling at 0.5 m/s^2: the limit is the fall
        slow.hold(0.02 * k, 20.0 - 0.5 * 0.02 * k)
    t_s, speed_mps = slow.last  # type: ignore[misc]
    assert slow(t_s + 0.5, sliding) == pytest.approx(speed_mps - 0.5 * limit_mps2)
