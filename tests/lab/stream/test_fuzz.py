"""A short fuzz of the stream parser (the long run, 10^6 inputs, is in bench/bench_stream.py)."""
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lab.stream import fuzz


@settings(max_examples=400, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(st.binary(max_size=300))
def test_any_bytes_parse_or_raise_a_stream_error(data):
    fuzz.one(data)


@settings(max_examples=300, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(st.integers(0, 7), st.integers(0, 3), st.binary(max_size=255))
def test_well_framed_packets_with_any_payload_decode_or_raise_a_stream_error(ptype, flags, payload):
    fuzz.one(fuzz.framed(ptype, flags, payload))


@settings(max_examples=200, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_mutated_real_packets_decode_or_raise_a_stream_error(data):
    seeds = fuzz.seed_packets()
    base = bytearray(seeds[data.draw(st.integers(0, len(seeds) - 1))])
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(base) - 1))
        base[i] = data.draw(st.integers(0, 255))
    fuzz.one(fuzz.refresh_crc(bytes(base)))
