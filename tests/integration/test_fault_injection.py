"""Fault injection: an adversarial node in its own process attacks the gateway while the rig
runs, all three on python-can's ``udp_multicast`` in a loopback-only network namespace
(``udp_pair.py`` with ``adversary.py``).

The attacks (``adversary.py``): commands without and with a wrong key, a flood of Resets
with the right key, forged wheel-speed frames that follow the rig's counter, spoofed frames
on the gateway's own output id, a flood on an input id. What must hold whatever the host's
load: every frame either side sent is received and counted, each attack under its reason,
the status flags the second senders, no valid wheel-speed estimate leaves the reach of
what the rig measured, and every process ends cleanly.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from test_udp_multicast import HERE, _counters, _namespace_prefix

from railobs.canbus.database import load_database
from railobs_gateway.secoc import write_key_file
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario, resolve

DATABASE = load_database()
STATUS = DATABASE.get_message_by_name("GwStatus")
SPEED = DATABASE.get_message_by_name("GwSpeed12")
WHEELS = DATABASE.get_message_by_name("RigWheelSpeed12")
SIGMAS = DATABASE.get_message_by_name("GwSpeedStd")
SIGMAS_PROMISED = 3.0
"""The promise of a valid estimate: within 3 sigma ..."""
BEYOND_SHARE = 0.02
"""... but for at most this share: a calibrated Gaussian error is beyond 3 sigma on 0.27 % of
the values, so of ~110 a run one is with a chance of ~26 % ..."""
SIGMAS_NEVER = 4.0
"""... and never beyond this (6e-5 of the values: once in ~150 runs)."""
SIGMA_RESOLUTION = 0.01
"""``EstWheel1SpeedStd``'s step, rad/s."""
WHEEL_CYCLE_S = 0.002
TRUTH_WINDOW_S = 0.05
"""How far back of its latest wheel frame an estimate's measurements may lie (plant s): the
measurement age the gateway takes (0.02 s) and the frames in flight."""
SIMULATED_S = 6.0
REACH = 1.2
"""A valid estimate stays within this share of the highest wheel speed the rig measured (the
forged frames claim half again as much)."""


def run_attacks(
    tmp: Path,
    prefix: list[str],
    bus: str,
    loop: str,
    pair_arguments: list[str],
    simulated_s: float = SIMULATED_S,
    observers: str = "",
) -> dict:  # type: ignore[type-arg]
    """Rig, gateway and adversary on a bus (``bus`` and ``loop``: the gateway config's
    tables' lines; ``observers`` its ``[[observers]]`` tables, the default if empty;
    ``pair_arguments``: ``udp_pair.py``'s after the key file), judged here."""
    text = resolve("paper1-case1").read_text(encoding="utf-8")
    scenario = tmp / "paper1-cut.toml"
    scenario.write_text(
        re.sub(r"(?m)^duration_s = .*$", f"duration_s = {simulated_s}", text, count=1), "utf-8"
    )
    key_file = tmp / "gateway.key"
    write_key_file(key_file)
    config = tmp / "gateway.toml"
    config.write_text(
        f"[bus]\n{bus}receive_buffer_bytes = 33554432\n"  # the flood counted, not lost
        f"[loop]\n{loop}{observers}[zenoh]\nenabled = false\n"
        f'[commands]\nenabled = true\nkey_file = "{key_file}"\n',
        encoding="utf-8",
    )
    out = tmp / "attacked.json"
    subprocess.run(
        [*prefix, sys.executable, str(HERE / "udp_pair.py"), str(scenario), str(config),
         str(out), str(key_file), *pair_arguments],
        check=True, timeout=2400,
    )  # fmt: skip
    report = json.loads(out.read_text(encoding="utf-8"))
    report["scenario"], report["simulated_s"] = str(scenario), simulated_s
    print(_outcome_table(report))
    return report  # type: ignore[no-any-return]


@pytest.fixture(scope="module", params=["loop", "process"])
def attacked(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:  # type: ignore[type-arg]
    """The attacks on a gateway receiving in its loop, and on one with a receiver process
    (whose second-sender table, counts and commands cross to the loop in shared memory)."""
    return run_attacks(
        tmp_path_factory.mktemp(f"attack-{request.param}"),
        _namespace_prefix(),
        'interface = "udp_multicast"\nchannel = "239.74.163.2"\n',
        f'rate_hz = 500.0\nreceiver = "{request.param}"\n',
        [],
    )


def _statuses(report: dict) -> list[dict]:  # type: ignore[type-arg]
    return [DATABASE.decode_message(STATUS.frame_id, bytes.fromhex(data))
            for _, frame_id, data in report["heard"] if frame_id == STATUS.frame_id]  # fmt: skip


def _gateways(report: dict) -> list[tuple[int, str]]:  # type: ignore[type-arg]
    """``(id, hex data)`` of each frame heard, the adversary's forged and spoofed ones left
    out: the rig's and the gateway's."""
    theirs = {*report["attacks"]["forged_data"], *report["attacks"]["spoofed_data"]}
    return [(frame_id, data) for _, frame_id, data in report["heard"] if data not in theirs]


def _reach(report: dict) -> tuple[float, float]:  # type: ignore[type-arg]
    """The highest wheel-1 speed the rig measured (its own frames, the forged ones left out)
    and the highest valid wheel-1 estimate on the bus."""
    frames = [(frame_id, DATABASE.decode_message(frame_id, bytes.fromhex(data)))
              for frame_id, data in _gateways(report)
              if frame_id in (WHEELS.frame_id, SPEED.frame_id)]  # fmt: skip
    measured = [s["Wheel1Speed"] for frame_id, s in frames if frame_id == WHEELS.frame_id]
    estimates = [s["EstWheel1Speed"] for frame_id, s in frames
                 if frame_id == SPEED.frame_id and s["EstWheel1SpeedValid"] == 1]  # fmt: skip
    return max(measured, default=0.0), max(estimates, default=0.0)


def _valid_errors(report: dict) -> list[tuple[float, float, float]]:  # type: ignore[type-arg]
    """``(plant s, error, sigma)`` of each valid wheel-1 estimate that went out with its sigma,
    against the offline truth. The estimate's plant time is that of the rig's latest wheel
    frame heard before it (frame ``k`` is due at ``k`` cycles); its error is the smallest over
    the truth of the :data:`TRUTH_WINDOW_S` before, which the measurements it used lie in.
    Estimates after the rig's last wheel frame are left out: the gateway predicts on past the
    run's end, where the rig has no truth (judged against its last, three came out 3.1 sigma
    off in one VM run, 1.4 rad/s after 0.1 s of torque)."""
    run = simulate(load_scenario(report["scenario"]))
    times, truth = np.asarray(run.time_s), np.asarray(run.state_of("omega_lr_radps"))
    frame, pending, errors, frames = -1, None, [], []
    for frame_id, data in _gateways(report):
        if frame_id == WHEELS.frame_id:
            frame += 1
        elif frame_id == SPEED.frame_id and frame >= 0:
            estimate = DATABASE.decode_message(frame_id, bytes.fromhex(data))
            valid = estimate["EstWheel1SpeedValid"] == 1
            pending = (frame * WHEEL_CYCLE_S, float(estimate["EstWheel1Speed"])) if valid else None
        elif frame_id == SIGMAS.frame_id and pending is not None:
            sigma = DATABASE.decode_message(frame_id, bytes.fromhex(data))["EstWheel1SpeedStd"]
            t_s, value = pending
            near = truth[(times >= t_s - TRUTH_WINDOW_S) & (times <= t_s + WHEEL_CYCLE_S)]
            if near.size and isinstance(sigma, float):
                errors.append((t_s, float(np.min(np.abs(near - value))), sigma))
                frames.append(frame)
            pending = None
    return [error for error, after in zip(errors, frames, strict=True) if after < frame]


def _outcome_table(report: dict) -> str:  # type: ignore[type-arg]
    counters, attacks = _counters(report), report["attacks"]["sent"]
    flags = Counter()  # type: ignore[var-annotated]
    for status in _statuses(report):
        flags["ForeignSender"] += status["ForeignSender"]
        flags["InputConflict"] += status["InputConflict"]
    peak, top = _reach(report)
    rows = [
        ("commands without or with a wrong key", attacks["unkeyed"] + attacks["wrong_key"],
         f"command-bad-mac {counters['rejected'].get('command-bad-mac', 0)}"),
        ("Reset flood with the key", attacks["reset_flood"],
         f"obeyed {counters['commands']}, command-rate "
         f"{counters['rejected'].get('command-rate', 0)}"),
        ("forged counter-following wheel speeds", attacks["forged"],
         f"counter-repeat {counters['rejected'].get('counter-repeat', 0)}, GwStatus "
         f"InputConflict in {flags['InputConflict']} frames"),
        ("spoofed GwSpeed12", attacks["spoofed"],
         f"foreign-sender {counters['rejected'].get('foreign-sender', 0)}, GwStatus "
         f"ForeignSender in {flags['ForeignSender']} frames"),
        ("flood on an input id", attacks["flood"],
         f"bad-checksum {counters['rejected'].get('bad-checksum', 0)}"),
    ]  # fmt: skip
    lines = ["| attack | frames | flagged |", "|---|---|---|"]
    lines += [f"| {a} | {n} | {f} |" for a, n, f in rows]
    lines.append(f"highest valid wheel-1 estimate {top:.2f} rad/s, rig's peak {peak:.2f} rad/s")
    wheel_frames = sum(1 for frame_id, _ in _gateways(report) if frame_id == WHEELS.frame_id)
    lines.append(f"rig wheel frames heard {wheel_frames}, the recorder's kernel drops "
                 f"{report['heard_dropped']}; gateway CAN frames too late "
                 f"{counters.get('can_late')}, its kernel drops "
                 f"{counters.get('kernel_dropped')}")  # fmt: skip
    errors = _valid_errors(report)
    if errors:
        worst = max(errors, key=lambda e: e[1] / e[2])
        lines.append(f"{len(errors)} valid wheel-1 estimates with sigma; largest error "
                     f"{max(e[1] for e in errors):.3f} rad/s; worst in sigmas {worst[1]:.3f} "
                     f"rad/s at sigma {worst[2]:.2f} (t {worst[0]:.3f} s)")  # fmt: skip
    return "\n".join(lines)


def test_every_process_ends_cleanly(attacked: dict) -> None:  # type: ignore[type-arg]
    assert attacked["gateway_exit"] == 0, attacked["gateway_stderr"]
    assert attacked["rig_exit"] == 0, attacked["rig_stderr"]
    assert attacked["adversary_exit"] == 0, attacked["adversary_stderr"]


def test_the_recorder_heard_every_frame_of_the_rig(attacked: dict) -> None:  # type: ignore[type-arg]
    """What the judgement of the estimates stands on: frame ``k`` of ``RigWheelSpeed12``
    is the plant's time ``k`` cycles, so none may be missing from the recording."""
    assert not attacked["heard_dropped"], attacked["heard_dropped"]
    wheel_frames = sum(1 for frame_id, _ in _gateways(attacked) if frame_id == WHEELS.frame_id)
    assert wheel_frames == round(attacked["simulated_s"] / WHEEL_CYCLE_S) + 1


def test_every_frame_sent_is_received_and_counted(attacked: dict) -> None:  # type: ignore[type-arg]
    """Received, or dropped by the kernel and counted so (SocketCAN; null on UDP)."""
    counters = _counters(attacked)
    rig_sent = int(re.search(r"rig: sent (\d+) frames", attacked["rig_stderr"]).group(1))  # type: ignore[union-attr]
    arrived = counters["received"] + (counters["kernel_dropped"] or 0)
    assert arrived == rig_sent + sum(attacked["attacks"]["sent"].values())
    outcomes = counters["used"] + counters["commands"] + counters["ignored"]
    assert counters["received"] == outcomes + sum(counters["rejected"].values())


def test_each_attack_is_refused_or_flagged_under_its_reason(attacked: dict) -> None:  # type: ignore[type-arg]
    counters, attacks = _counters(attacked), attacked["attacks"]["sent"]
    rejected = counters["rejected"]
    # Each command is judged on its MAC or refused unread by the rate, never obeyed without
    # the key. How many the rate lets through depends on when the gateway reads them.
    unkeyed = attacks["unkeyed"] + attacks["wrong_key"]
    assert 1 <= rejected["command-bad-mac"] <= unkeyed
    assert counters["commands"] <= attacks["reset_flood"]
    judged = counters["commands"] + rejected["command-bad-mac"] + rejected.get("command-rate", 0)
    assert judged == unkeyed + attacks["reset_flood"]
    assert rejected["foreign-sender"] == attacks["spoofed"]
    assert rejected["bad-checksum"] == attacks["flood"]
    assert attacks["forged"] > 0 and rejected["counter-repeat"] > 0
    statuses = _statuses(attacked)
    assert any(s["ForeignSender"] for s in statuses)
    assert any(s["InputConflict"] for s in statuses)
    health = DATABASE.get_message_by_name("GwInputHealth").frame_id
    conflicts = [DATABASE.decode_message(health, bytes.fromhex(data))["InputConflict"]
                 for _, frame_id, data in attacked["heard"] if frame_id == health]  # fmt: skip
    assert 1 in conflicts  # bit 0, RigWheelSpeed12: the frame the forger follows, and only it


def test_no_valid_estimate_leaves_the_reach_of_what_the_rig_measured(attacked: dict) -> None:  # type: ignore[type-arg]
    peak, top = _reach(attacked)
    assert peak > 1.0  # the rig spun up
    assert top <= REACH * peak, (top, peak)


def test_no_valid_estimate_is_far_beyond_its_sigma_from_the_offline_truth(attacked: dict) -> None:  # type: ignore[type-arg]
    """The promise is 3 sigma. Over six runs after the adversary's authenticated Resets
    the worst of ~110 valid estimates a run was 1.6-3.0 sigma, now that a restarted filter
    is valid only once its innovations say it has settled (settling on time alone, it
    reached 3.6 sigma); ~2.5 sigma without attacks. The bounds catch what the attacks did
    before the gateway distrusted a channel a second sender follows (60 sigma) or trusted
    it again at once (5 sigma)."""
    errors = _valid_errors(attacked)
    assert errors
    assert_within_their_sigma(errors)


def assert_within_their_sigma(errors: list[tuple[float, float, float]]) -> None:
    """None beyond :data:`SIGMAS_NEVER`, at most :data:`BEYOND_SHARE` beyond the promise."""

    def beyond(sigmas: float) -> list[tuple[float, float, float]]:
        return [e for e in errors if e[1] > sigmas * e[2] + SIGMA_RESOLUTION]

    assert not beyond(SIGMAS_NEVER), beyond(SIGMAS_NEVER)
    assert len(beyond(SIGMAS_PROMISED)) <= BEYOND_SHARE * len(errors), beyond(SIGMAS_PROMISED)
