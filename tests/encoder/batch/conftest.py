"""Tiny generated programmes for the batch tests (160x90, a few seconds, French speech over music)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """{name: Sample}: 'one' (6 s, one utterance) and 'two' (10 s, two voices)."""
    from cuecast.demo import short_programme
    from cuecast.material import programmes
    d = tmp_path_factory.mktemp("batch-samples")
    out = {}
    for name, seconds, lines in (("one", 6, 1), ("two", 10, 2)):
        programmes.PROGRAMMES[name] = short_programme(name, seconds, lines)
        try:
            out[name] = programmes.build(name, d, size=(160, 90), preset="ultrafast")
        finally:
            programmes.PROGRAMMES.pop(name, None)
    return out

