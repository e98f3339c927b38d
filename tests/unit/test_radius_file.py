"""The learnt wheel radii kept across restarts (:mod:`railobs_gateway.radius_file`)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from railobs.observers import Observer, ObserverSettings, build_observer
from railobs.plants import load_plant
from railobs_gateway.radius_file import RadiusKeeper, load_radii, radii_document, write_radii


def _observers() -> list[Observer]:
    plant = load_plant("running-gear")
    return [
        build_observer(
            name,
            plant,
            settings=ObserverSettings(),
            tuning=None,
            initial_speed_mps=1.0,
            initial_mu0=0.3,
        )
        for name in ("ekf-mu", "ekf-pe")
    ]


def _learnt(observer: Observer, corrections: list[float]) -> None:
    learnt = observer.learnt_radii
    assert learnt is not None
    learnt[1].load(np.array(corrections), np.full(len(corrections), 4e-4))


def test_the_radii_written_are_the_radii_read_back(tmp_path: Path) -> None:
    """ekf-mu's four learnt radii go to the file and come back to a new gateway's ekf-mu;
    ekf-pe learns none and is not in the file; no staged file is left behind."""
    path = tmp_path / "radii.json"
    before = _observers()
    _learnt(before[0], [-0.008, -0.004, 0.0, 0.003])
    write_radii(path, radii_document("running-gear", before))
    assert sorted(json.loads(path.read_text())["observers"]) == ["ekf-mu"]
    assert [p.name for p in tmp_path.iterdir()] == ["radii.json"]
    after = _observers()
    assert load_radii(path, "running-gear", after) == 4
    learnt = after[0].learnt_radii
    assert learnt is not None
    np.testing.assert_allclose(learnt[1].correction, [-0.008, -0.004, 0.0, 0.003], atol=1e-12)
    np.testing.assert_allclose(learnt[1].std, 4e-4, rtol=1e-9)


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("{not json", "unreadable"),
        ('{"format": "railobs-radii/1", "plant": "locomotive", "observers": {}}', "locomotive"),
        ('{"format": "something else"}', "not a railobs-radii/1 file"),
        (
            '{"format": "railobs-radii/1", "plant": "running-gear", "observers": '
            '{"ekf-mu": {"lr": {"correction": 0.5, "std": 1e-4}}}}',
            "no radius's",
        ),
    ],
)
def test_a_file_that_cannot_be_used_is_said_and_the_prior_stands(
    tmp_path: Path, text: str, said: str, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "radii.json"
    path.write_text(text)
    observers = _observers()
    with caplog.at_level(logging.WARNING, logger="railobs_gateway.radius_file"):
        assert load_radii(path, "running-gear", observers) == 0
    assert said in caplog.text and str(path) in caplog.text
    learnt = observers[0].learnt_radii
    assert learnt is not None and not learnt[1].correction.any()


def test_no_file_yet_is_a_first_start(tmp_path: Path) -> None:
    assert load_radii(tmp_path / "absent.json", "running-gear", _observers()) == 0


def test_the_keeper_writes_what_is_learnt_when_it_closes(tmp_path: Path) -> None:
    path = tmp_path / "radii.json"
    observers = _observers()
    keeper = RadiusKeeper(path, "running-gear", observers, interval_s=3600.0)
    keeper.start()
    _learnt(observers[0], [0.001, 0.002, 0.003, 0.004])
    keeper.close()
    kept = json.loads(path.read_text())["observers"]["ekf-mu"]
    assert [kept[w]["correction"] for w in ("lr", "ll", "tr", "tl")] == pytest.approx(
        [0.001, 0.002, 0.003, 0.004]
    )
    assert keeper.failures == 0


def test_a_keeper_that_cannot_write_counts_it_and_goes_on(tmp_path: Path) -> None:
    observers = _observers()
    _learnt(observers[0], [0.001, 0.0, 0.0, 0.0])
    keeper = RadiusKeeper(tmp_path / "missing" / "radii.json", "running-gear", observers, 3600.0)
    keeper.close()
    assert keeper.failures == 1
