"""The one checked step every reader of the bus takes a frame through."""

from __future__ import annotations

from pathlib import Path

import can

from railobs.canbus.codec import FrameDecoder, FrameEncoder, Reading, Reject, Rejection
from railobs.canbus.ingest import ingest
from railobs.canbus.mapping import shipped_mapping
from railobs_sim.canlog import read_log

MAPPING = shipped_mapping()
GEAR = MAPPING.plants["running-gear"]


def _wheel_frame(encoder: FrameEncoder, timestamp: float = 0.0) -> can.Message:
    frame_id, data = encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 1.0, "Wheel2Speed": 1.0})
    return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                       timestamp=timestamp)  # fmt: skip


def test_error_and_remote_frames_are_not_data_frames_and_the_rest_is_decoded() -> None:
    decoder = FrameDecoder(MAPPING.database, GEAR)
    for odd in (
        can.Message(arbitration_id=0x100, is_error_frame=True),
        can.Message(arbitration_id=0x100, is_remote_frame=True, is_extended_id=False),
    ):
        result = ingest(decoder, odd, 0.0)
        assert isinstance(result, Rejection) and result.reason is Reject.NOT_A_DATA_FRAME
    reading = ingest(decoder, _wheel_frame(FrameEncoder(MAPPING.database)), 0.0)
    assert isinstance(reading, Reading) and reading.channels == ("omega_lr_radps", "omega_ll_radps")


def test_a_log_reader_counts_an_error_frame_among_what_it_received(tmp_path: Path) -> None:
    """``railobs eval``'s reader, like the gateway's, counts every frame: used or rejected."""
    encoder = FrameEncoder(MAPPING.database)
    path = tmp_path / "with-an-error.log"
    with can.Logger(path) as logger:
        for k in range(5):
            logger(_wheel_frame(encoder, 0.002 * k))
        logger(can.Message(arbitration_id=0x100, is_error_frame=True, timestamp=0.011))
    log = read_log(path, "running-gear")
    assert log.received == 6 and log.used == 5
    assert log.rejected == {Reject.NOT_A_DATA_FRAME.value: 1}
