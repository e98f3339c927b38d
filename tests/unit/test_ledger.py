"""What a watcher received of each gateway: loss is a gap in an estimate's sequence numbers,
told apart from a silence and from a restart (a new session, its numbers from 1 again)."""

from __future__ import annotations

from railobs_gateway import ledger as ledger_module
from railobs_gateway.counters import Counters
from railobs_gateway.ledger import SILENCE_S, Ledger
from railobs_gateway.payload import EstimateSample, LoopStatus, StatusPayload

KEY = "railobs/rig/gear1/est/ekf-mu"


def _sample(seq: int) -> object:
    return EstimateSample(
        t_s=seq * 0.02, seq=seq, observer="ekf-mu", health=0, names=("v",), values=[1.0],
        valid=[True], std=[0.1], units={"v": "m/s"},
    ).payload()  # fmt: skip


def _take(ledger: Ledger, seqs: list[int], source: str = "a", start_s: float = 0.0) -> None:
    for k, seq in enumerate(seqs):
        ledger.take(KEY, _sample(seq), source, start_s + 0.02 * k)  # type: ignore[arg-type]


def test_a_gap_in_the_sequence_is_loss_with_the_receive_times_either_side() -> None:
    ledger = Ledger()
    _take(ledger, [1, 2, 3, 7, 8])
    track = ledger.gateways["railobs/rig/gear1"].runs["a"].keys[KEY]
    assert ledger.lost_by_gateway()["railobs/rig/gear1"] == 3 and track.received == 5
    assert [(g.missing, g.after_s, g.resumed_s) for g in track.gaps] == [(3, 0.04, 0.06)]


def test_a_silence_is_kept_without_loss_and_a_repeat_is_out_of_order() -> None:
    ledger = Ledger()
    ledger.take(KEY, _sample(1), "a", 0.0)  # type: ignore[arg-type]
    ledger.take(KEY, _sample(2), "a", SILENCE_S + 0.5)  # type: ignore[arg-type]
    ledger.take(KEY, _sample(2), "a", SILENCE_S + 0.6)  # type: ignore[arg-type]
    track = ledger.gateways["railobs/rig/gear1"].runs["a"].keys[KEY]
    assert ledger.lost_by_gateway()["railobs/rig/gear1"] == 0 and track.out_of_order == 1
    assert [(g.missing, g.resumed_s) for g in track.gaps] == [(0, SILENCE_S + 0.5)]


def test_a_restarted_gateway_is_a_new_run_not_a_jump_back() -> None:
    ledger = Ledger()
    _take(ledger, [1, 2, 3], source="first")
    _take(ledger, [1, 2], source="second", start_s=5.0)
    ledger.token("railobs/rig/gear1", False, 4.0)
    ledger.token("railobs/rig/gear1", True, 4.9)
    summary = ledger.summary()["railobs/rig/gear1"]
    assert {s: r["received"] for s, r in summary["runs"].items()} == {"first": 3, "second": 2}
    assert all(r["keys"][KEY]["out_of_order"] == 0 for r in summary["runs"].values())
    assert (
        summary["liveliness"] == [(4.0, False), (4.9, True)]
        and ledger.lost_by_gateway()["railobs/rig/gear1"] == 0
    )


def test_what_is_kept_is_bounded_and_the_rest_counted(monkeypatch: object) -> None:
    monkeypatch.setattr(ledger_module, "MAX_GAPS", 2)  # type: ignore[attr-defined]
    monkeypatch.setattr(ledger_module, "MAX_RUNS", 1)  # type: ignore[attr-defined]
    ledger = Ledger()
    _take(ledger, [1, 3, 5, 7, 9])
    _take(ledger, [1], source="another")
    gateway = ledger.gateways["railobs/rig/gear1"]
    track = gateway.runs["a"].keys[KEY]
    assert len(track.gaps) == 2 and track.gaps_not_kept == 2 and track.lost == 4
    assert list(gateway.runs) == ["a"] and gateway.runs_not_kept == 1


def test_the_status_is_sequenced_too_and_its_counters_kept() -> None:
    ledger = Ledger()
    status = "railobs/rig/gear1/status"
    for k, seq in enumerate((1, 2, 4)):
        payload = StatusPayload(
            version=1, t_s=k * 0.5, seq=seq, primary="ekf-mu", observers=("ekf-mu",), health={},
            stale_inputs=(), foreign_sender=False, kernel_drops=False, input_conflicts=(),
            implausible_inputs=(), loop=LoopStatus(rate_hz=500.0, overruns=0, last_lateness_us=0.0),
            counters=Counters().payload(),
        )  # fmt: skip
        ledger.take(status, payload, "a", k * 0.5)
    run = ledger.gateways["railobs/rig/gear1"].runs["a"]
    assert (
        ledger.lost_by_gateway()["railobs/rig/gear1"] == 1 and run.keys[status].gaps[0].missing == 1
    )
    assert run.published == 0 and run.dropped == 0
