"""The gateway's memory of the frames it sent, by which the receiver tells its own frames
heard back (UDP multicast loops them) from a second sender's."""

from railobs_gateway.receiver import EchoMemory


def test_it_knows_the_last_frames_sent_and_forgets_the_oldest() -> None:
    memory = EchoMemory(size=3)
    for k in range(4):
        memory.append((0x300, bytes([k])))
    assert (0x300, bytes([0])) not in memory  # pushed out by the fourth
    assert all((0x300, bytes([k])) in memory for k in (1, 2, 3))
    assert (0x301, bytes([3])) not in memory and (0x300, bytes([3, 0])) not in memory


def test_a_frame_sent_twice_is_known_until_its_last_sending_leaves() -> None:
    memory = EchoMemory(size=3)
    twice = (0x300, b"\x01")
    for frame in (twice, (0x301, b"\x02"), twice, (0x302, b"\x03")):
        memory.append(frame)
    assert twice in memory  # its first sending has left, its second has not
    memory.append((0x303, b"\x04"))
    memory.append((0x304, b"\x05"))
    assert twice not in memory
