import pytest

from codec.errors import StreamError
from codec.stream import packet
from codec.stream.packet import Packet


def _pkts(n, seed=0):
    import random
    rnd = random.Random(seed)
    return [Packet(packet.T_K, i, 100 * i, bytes(rnd.randrange(256) for _ in range(rnd.randrange(3, 40))), 1)
            for i in range(n)]


def test_packet_round_trips_and_has_seven_bytes_of_overhead():
    p = Packet(packet.T_K, 200, 65535, b"hello", 1)
    b = p.to_bytes()
    assert len(b) == len(b"hello") + packet.OVERHEAD == len(b"hello") + 7
    assert packet.parse(b) == p


@pytest.mark.parametrize("pos", [0, 1, 3, 4, 6, 10])
def test_any_damaged_byte_is_caught(pos):
    b = bytearray(Packet(packet.T_K, 3, 77, b"payload").to_bytes())
    b[pos] ^= 0x10
    with pytest.raises(StreamError):
        packet.parse(bytes(b))


def test_a_newer_format_version_is_refused_with_advice():
    b = bytearray(Packet(packet.T_K, 3, 77, b"x").to_bytes())
    b[0] = (2 << 5) | (b[0] & 0x1F)
    from codec import fec
    b[-2:] = fec.crc16(bytes(b[:-2])).to_bytes(2, "big")
    with pytest.raises(StreamError, match="version 2"):
        packet.parse(bytes(b))


def test_time_and_sequence_unwrap_across_the_wrap():
    assert packet.unwrap(5, 65530) == 65541
    assert packet.unwrap(65530, 65541) == 65530
    assert packet.unwrap(2, 250, packet.SEQ_MOD) == 258


@pytest.mark.parametrize("lost", [[0], [7], [2, 5], [3, 8], [8, 9]])
def test_fec_restores_any_m_lost_packets_of_a_group(lost):
    pk = _pkts(8)
    rows = [p.to_bytes() for p in pk]
    par = packet.parity_packets(packet.T_K, rows, 0, 0, 2)
    have = {i: r for i, r in enumerate(rows) if i not in lost}
    pr = {}
    for p in par:
        _, j, m, k, row, _ = packet.parity_info(packet.parse(p.to_bytes()))
        if 8 + j not in lost:
            pr[j] = row
    got = packet.restore(have, pr, 8, 2)
    assert got == {i: rows[i] for i in lost if i < 8}


def test_fec_reports_a_group_it_cannot_restore():
    rows = [p.to_bytes() for p in _pkts(8)]
    par = packet.parity_packets(packet.T_K, rows, 0, 0, 2)
    pr = {j: packet.parity_info(p)[4] for j, p in enumerate(par)}
    with pytest.raises(StreamError):
        packet.restore({i: r for i, r in enumerate(rows) if i > 2}, pr, 8, 2)


def test_mac_accepts_the_broadcaster_and_rejects_a_forgery():
    rows = [p.to_bytes() for p in _pkts(4)]
    tag = packet.mac_tag(b"broadcaster key", rows)
    assert packet.mac_ok(b"broadcaster key", rows, tag)
    assert not packet.mac_ok(b"another key", rows, tag)
    forged = list(rows)
    forged[2] = Packet(packet.T_K, 2, 200, b"forged").to_bytes()
    assert not packet.mac_ok(b"broadcaster key", forged, tag)


def test_split_resynchronizes_after_damage():
    pk = _pkts(5, 3)
    data = bytearray(b"".join(p.to_bytes() for p in pk))
    n0 = len(pk[0].to_bytes())
    data[n0 + 6] ^= 0xFF  # damage the second packet
    got = [p for _, p in packet.split(bytes(data))]
    good = [p for p in got if p is not None]
    assert pk[0] in good and pk[2] in good and pk[4] in good and pk[1] not in good


def test_layer_of_names_the_layer_a_data_parity_or_mac_packet_serves():
    from codec.stream.packet import T_K, T_MAC, T_P, T_PARITY, Packet, layer_of, mac_packet
    assert layer_of(Packet(T_K, 1, 0, b"abc", 0)) == T_K
    assert layer_of(Packet(T_P, 1, 0, b"abc", 0)) == T_P
    assert layer_of(mac_packet(b"key", T_P, [b"x", b"y"], 3, 0)) == T_P
    assert layer_of(Packet(T_PARITY, 1, 0, b"\xff", 0)) is None        # too short: damaged
    assert layer_of(Packet(T_MAC, 1, 0, b"\x00" * 3, 0)) is None
