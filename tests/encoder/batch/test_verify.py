"""encoder.batch.verify: the self-check reads the keys back from the file and can tell when they don't come."""

from __future__ import annotations

import subprocess
from dataclasses import replace

import pytest

from codec import rng
from codec.media import ffmpeg_exe
from codec.score import KeyGesture, Score
from encoder.batch.verify import TIME_TOLERANCE_MS, compare_keys, self_check

pytestmark = pytest.mark.slow


def _key(t: int, shape: int = 1, placement: int = 2) -> KeyGesture:
    return KeyGesture(shape, placement, "CV", ["p", "a"], shape_onset_ms=t - 200, shape_target_ms=t,
                      shape_offset_ms=t + 100, placement_onset_ms=t - 220, placement_target_ms=t,
                      placement_offset_ms=t + 120)


def test_compare_keys_accepts_the_k_layer_grid_and_names_the_first_difference():
    sent = Score(keys=[_key(1000), _key(1400, 5), _key(1800, 2, 3)])
    grid = Score(keys=[replace(k, shape_target_ms=k.shape_target_ms + TIME_TOLERANCE_MS) for k in sent.keys])
    assert compare_keys(sent, grid) == (3, TIME_TOLERANCE_MS, "")
    shifted = Score(keys=[sent.keys[0], replace(sent.keys[1], placement_onset_ms=1190), sent.keys[2]])
    n, worst, why = compare_keys(sent, shifted)
    assert n == 1 and worst == 10 and "key 1" in why and "10 ms" in why
    other = Score(keys=[sent.keys[0], sent.keys[1], _key(1800, 2, 4)])
    assert "key 2" in compare_keys(sent, other)[2] and "placement 4" in compare_keys(sent, other)[2]
    assert compare_keys(sent, Score(keys=sent.keys[:2]))[2] == "3 keys sent, 2 read back"


@pytest.fixture(scope="module")
def marked(tiny, tmp_path_factory):
    from encoder.pipeline import EncodeOptions, encode
    s = tiny["one"]
    out = tmp_path_factory.mktemp("verify") / "one.cs.mp4"
    _, sent = encode(s.media, out, s.srt, EncodeOptions())
    return out, sent


def test_the_keys_of_a_marked_file_come_back_and_not_with_another_key_or_from_the_unmarked_input(marked, tiny):
    out, sent = marked
    c = self_check(out, sent, rng.DEFAULT_KEY)
    assert c.ok and c.keys_back == c.keys_sent == len(sent.keys) > 10 and c.k_windows_lost == 0
    assert c.worst_time_error_ms <= TIME_TOLERANCE_MS
    assert not self_check(out, sent, b"another broadcaster").ok
    c = self_check(tiny["one"].media, sent, rng.DEFAULT_KEY)
    assert not c.ok and "no cuecast stream" in c.reason


def test_a_marked_file_missing_its_first_seconds_fails_the_self_check(marked, tmp_path):
    out, sent = marked                 # (a file cut at its end still passes: the keys travel ahead of time)
    cut = tmp_path / "cut.mp4"
    r = subprocess.run([ffmpeg_exe(), "-v", "error", "-ss", "2.5", "-i", str(out), "-c", "copy", str(cut)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    c = self_check(cut, sent, rng.DEFAULT_KEY)
    assert not c.ok and c.keys_back < c.keys_sent
