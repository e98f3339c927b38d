"""Scenario keys for the track (friction over distance, per contact) and the observer's belief
apart from its initial estimate: each takes effect in the simulated truth or the observer, and
each mistake is a named error."""

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from railobs.config import ConfigError
from railobs_sim.evaluate import build_for, score
from railobs_sim.reference import integration_error
from railobs_sim.runner import simulate
from railobs_sim.scenario import bundled_scenarios, load_scenario, parse_scenario

PAPER1 = bundled_scenarios()["paper1-case1"]
DROP_AT_M = 8.0
"""Where the track's friction drops in the distance case: a few seconds into the traction."""


def _paper1(**changes: Any) -> dict[str, Any]:
    """Paper 1's case 1, shortened, with ``changes`` replacing whole tables."""
    with PAPER1.open("rb") as file:
        document = tomllib.load(file)
    document["scenario"]["duration_s"] = 6.0
    document.update(changes)
    return document


def _parsed(document: dict[str, Any]) -> Any:
    return parse_scenario(document, source="my-scenario.toml")


def test_friction_over_distance_drops_where_the_reference_has_travelled_that_far() -> None:
    track = {"distance_m": [0.0, DROP_AT_M, DROP_AT_M], "mu0": [0.3, 0.3, 0.15]}
    run = simulate(_parsed(_paper1(track=track)))
    travelled = (
        np.concatenate(
            ([0.0], np.cumsum(0.5 * (run.reference_speed_mps[1:] + run.reference_speed_mps[:-1])))
        )
        * np.diff(run.time_s, prepend=0.0).mean()
    )
    reached = run.time_s[np.argmax(travelled >= DROP_AT_M)]
    dropped = run.time_s[np.argmax(run.mu0[:, 0] < 0.2)]
    assert 1.0 < reached < run.time_s[-1]  # the drop is inside the run, not at a time
    assert abs(dropped - reached) <= 0.01
    assert np.all(run.mu0[run.time_s < reached - 0.01] == 0.3)


def test_friction_over_distance_is_integrated_as_accurately_as_over_time() -> None:
    track = {"distance_m": [0.0, DROP_AT_M, DROP_AT_M + 0.5], "mu0": [0.3, 0.3, 0.15]}
    scenario = _parsed(_paper1(track=track))
    error = integration_error(scenario, simulate(scenario))
    assert error.within_bound  # docs/sweep.md's bound


def test_an_offset_changes_the_friction_under_its_contacts_only() -> None:
    track = {"time_s": [0.0], "mu0": [0.3], "offset": {"ll": -0.1, "tl": -0.1}}
    run = simulate(_parsed(_paper1(track=track)))
    assert run.contact_names == ("lr", "ll", "tr", "tl")
    assert np.allclose(run.mu0[:, [0, 2]], 0.3) and np.allclose(run.mu0[:, [1, 3]], 0.2)
    left, right = np.abs(run.creep_force_n[:, [1, 3]]), np.abs(run.creep_force_n[:, [0, 2]])
    assert left.max() <= 0.2 * run.normal_force_n.max() + 1e-6
    assert right.max() > left.max()  # the dry side carries more than the wet side can


@pytest.mark.parametrize(
    ("track", "key", "words"),
    [
        ({"mu0": [0.3]}, "track", "time_s or over distance_m"),
        ({"time_s": [0.0], "distance_m": [0.0], "mu0": [0.3]}, "track", "not both"),
        ({"time_s": [0.0], "mu0": [0.3], "offset": {"rl": 0.1}}, "track.offset.rl", "lr, ll"),
        ({"time_s": [0.0], "mu0": [0.3], "offset": {"ll": -0.3}}, "track.offset.ll", "(0, 1]"),
        ({"time_s": [0.0], "mu0": [0.3], "offset": {"ll": "wet"}}, "track.offset.ll", "number"),
        ({"time_s": [0.0], "mu0": [0.3], "offset": 0.1}, "track.offset", "table"),
        ({"distance_m": [5.0, 1.0], "mu0": [0.3, 0.2]}, "track.mu0 time_s", "decrease"),
    ],
)
def test_a_mistake_in_the_track_is_a_named_error(
    track: dict[str, Any], key: str, words: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        _parsed(_paper1(track=track))
    assert caught.value.key == key and words in caught.value.message


def test_the_belief_is_what_ekf_pe_returns_to_and_the_initial_estimate_where_it_starts() -> None:
    """Coasting from the start (no torque): the wheels do not hold the friction off, so
    ekf-pe's estimate leaves its initial value for its belief within a few return times."""
    coasting = {"time_s": [0.0], "motor_torque_nm": [0.0]}
    observer = {"initial_speed_mps": 0.1, "initial_mu0": 0.35, "belief_mu0": 0.2}
    scenario = _parsed(_paper1(command=coasting, observer=observer))
    run = simulate(scenario)
    _, estimates = score(build_for("ekf-pe", scenario, run), run)
    mu = estimates.column("mu_lr")
    assert abs(mu[0] - 0.35) < 0.01
    assert abs(mu[-1] - 0.2) < 0.01
    assert scenario.observer_belief_mu0() == 0.2


def test_without_a_belief_the_initial_estimate_is_the_belief() -> None:
    scenario = _parsed(_paper1(observer={"initial_mu0": 0.25}))
    assert scenario.observer_belief_mu0() == 0.25
    assert _parsed(_paper1()).observer_belief_mu0() == 0.3  # the track's at the start


def test_a_scenario_file_takes_the_new_keys(tmp_path: Path) -> None:
    text = PAPER1.read_text(encoding="utf-8").replace(
        "[observer]\n", "[track.offset]\nll = -0.05\n\n[observer]\nbelief_mu0 = 0.25\n"
    )
    path = tmp_path / "wet-left.toml"
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    assert np.allclose(scenario.track.offset, [0.0, -0.05, 0.0, 0.0])
    assert scenario.observer_belief_mu0() == 0.25
