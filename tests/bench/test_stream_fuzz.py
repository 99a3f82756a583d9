"""bench.stream_fuzz, a short run: real streams with hostile valid-CRC packets (hypothesis) and byte
mutations, through every decoder path. The long run (20,000 cases) is ``python -m bench fuzz``."""

import collections

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bench import stream_fuzz as F


@pytest.fixture(scope="module", autouse=True)
def warm():
    F.seeds()
    sd = F.seeds()[0]
    F.run(sd, "warm-up", b"".join(sd.packets))          # the decoder paths' imports


def _handled(o: F.Outcome) -> None:
    assert o.error is None, (o.seed, o.kind, o.error)
    assert o.cpu_s <= 1.0, (o.seed, o.kind, o.cpu_s)
    if o.peak_bytes is not None:
        assert o.peak_bytes < 200e6


@pytest.mark.slow
@pytest.mark.parametrize("n", range(0, len(F.MUTATIONS) * 9, 1))
def test_every_mutation_of_every_seed_stream_is_handled(n):
    sd, kind, b = F.mutated_case(n)
    assert kind == F.MUTATIONS[n // 9] and sd is F.seeds()[n % 9]
    _handled(F.run(sd, kind, b, trace=n % 9 == 2))


@pytest.mark.slow
def test_valid_crc_packets_with_extreme_fields_in_real_streams_are_refused_by_name():
    seen: collections.Counter = collections.Counter()

    @settings(max_examples=40, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def one(data):
        sd, kind, b = F.hostile_case(data.draw, st)
        o = F.run(sd, kind, b)
        _handled(o)
        seen.update(o.rejections)
    one()
    # past the CRC and the parser, to the bounds they are made to test
    bounds = set(seen) - {"K payload", "P payload", "MAC"}
    assert len(seen) >= 3 and any(f.startswith("K ") for f in bounds) and any(f.startswith("P ") for f in bounds), seen


@pytest.mark.slow
def test_an_exception_that_is_not_a_cuecast_error_is_reported_as_an_internal_error(monkeypatch):
    from codec.stream import reassembly
    sd = next(s for s in F.seeds() if "P" in s.name)
    monkeypatch.setattr(reassembly.Reassembler, "p_track", lambda *a, **k: [][0])
    o = F.run(sd, "plain", b"".join(sd.packets))
    assert o.error and o.error.startswith("IndexError")


def test_a_track_longer_than_the_programme_is_an_internal_error():
    import numpy as np
    with pytest.raises(F.InternalError):
        F._check_track(np.zeros((120 * 60, 29)), 120, 10_000, "unpack")
    F._check_track(np.zeros((120 * 21, 29)), 120, 10_000, "unpack")
