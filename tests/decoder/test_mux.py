"""decoder.mux: the cuer composited in a corner, everything else passed through."""

from fractions import Fraction

import av
import numpy as np
import pytest

from codec.errors import InputError, MediaError
from codec.probe import probe
from codec.mediaread import video_frames
from cuecast.material.programmes import sync_offsets, sync_programme
from decoder.mux import composite, parse_size, placement

pytestmark = pytest.mark.slow


def packets(path):
    out = {}
    with av.open(str(path)) as c:
        for p in c.demux():
            if p.size == 0 and p.pts is None:
                continue
            out.setdefault(p.stream_index, []).append((p.pts, p.dts, p.duration, bytes(p)))
    return out


def overlay(place, n, colour=(255, 0, 0), alpha=255):
    """n frames: a filled rectangle with a transparent 4-pixel border and a moving bar."""
    for k in range(n):
        f = np.zeros((place.height, place.width, 4), np.uint8)
        f[4:-4, 4:-4] = (*colour, alpha)
        x = (k * 3) % (place.width - 10) + 4
        f[4:-4, x:x + 4] = (255, 255, 255, 255)
        yield f


@pytest.mark.parametrize("corner", ["bottom-right", "bottom-left", "top-right", "top-left"])
def test_placement_puts_the_overlay_in_its_corner_inside_the_margin(corner):
    p = placement(1280, 720, corner, "30%", aspect=Fraction(4, 5))
    assert (p.height, p.width) == (216, 172)
    m = 28                                                      # 4 % of 720, even
    assert p.x == (m if "left" in corner else 1280 - m - 172)
    assert p.y == (m if "top" in corner else 720 - m - 216)
    assert all(v % 2 == 0 for v in (p.x, p.y, p.width, p.height))


def test_sizes_are_read_as_shares_of_the_picture_height():
    assert parse_size("30%") == Fraction(3, 10) == parse_size("0.3") == parse_size(0.3)
    for bad in ("huge", "0%", "150%", "-3"):
        with pytest.raises(InputError, match="--size"):
            parse_size(bad)
    with pytest.raises(InputError, match="--corner"):
        placement(640, 360, "middle")


@pytest.fixture(scope="module", params=["mp4", "ts"])
def cued(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(f"comp-{request.param}")
    src = d / f"prog.{request.param}"
    sync_programme(src, duration_ms=4000)
    place = placement(320, 240, "bottom-right", "40%")
    out = d / f"cued.{request.param}"
    report = composite(src, out, overlay(place, 100), place)
    return src, out, place, report


def test_the_overlay_is_drawn_in_the_corner_and_the_rest_of_the_picture_kept(cued):
    src, out, place, report = cued
    assert report.frames == 100
    a = list(video_frames(src, pix_fmt="rgb24"))
    b = list(video_frames(out, pix_fmt="rgb24"))
    assert len(a) == len(b) == 100
    k = 10
    inside = b[k][place.y + 10:place.y + place.height - 10, place.x + 10:place.x + 10 + 20].astype(int)
    assert inside[..., 0].mean() > 200 and inside[..., 1].mean() < 60         # red where the cuer is
    outside = (slice(0, place.y - 4), slice(0, 320))
    diff = np.abs(a[k][outside].astype(int) - b[k][outside].astype(int))
    assert diff.mean() < 12                                                   # the programme elsewhere


def test_audio_and_other_streams_pass_through_bit_identical(cued):
    src, out, _, report = cued
    pa, pb = packets(src), packets(out)
    copied = [s for s in report.streams if s["action"] == "copied"]
    assert sum(s["kind"] == "audio" for s in copied) == 2
    for s in copied:
        assert pb[s["output_index"]] == pa[s["input_index"]], s
    i, o = probe(src), probe(out)
    assert abs(o.duration_ms - i.duration_ms) <= 40
    v, w = i.video_stream(0), o.video_stream(0)
    assert (w.codec, w.frame_rate, w.width, w.height, w.pix_fmt) == (v.codec, v.frame_rate, v.width, v.height, v.pix_fmt)


def test_sync_is_unchanged_by_compositing(cued):
    src, out, _, _ = cued
    assert np.max(np.abs(sync_offsets(out) - sync_offsets(src))) < 2.0


def test_a_short_overlay_leaves_the_rest_clean_and_a_long_one_is_cut(tmp_path):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=2000, second_audio=False, subtitles_track=False, chapters=False)
    place = placement(320, 240, "top-left", "25%")
    short = tmp_path / "short.mp4"
    composite(src, short, overlay(place, 10), place)
    frames = list(video_frames(short, pix_fmt="rgb24"))
    assert len(frames) == 50
    cell = (slice(place.y + 8, place.y + place.height - 8), slice(place.x + 8, place.x + 14))
    assert frames[5][cell][..., 0].mean() > 200
    assert frames[30][cell][..., 0].mean() < 160
    long = tmp_path / "long.mp4"
    r = composite(src, long, overlay(place, 500), place)
    assert len(list(video_frames(long, pix_fmt="gray"))) == 50
    assert r.frames <= 500


def test_a_failing_overlay_leaves_no_output(tmp_path):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=2000, second_audio=False, subtitles_track=False, chapters=False)
    place = placement(320, 240)

    def frames():
        yield from overlay(place, 5)
        raise RuntimeError("renderer crashed")

    out = tmp_path / "cued.mp4"
    with pytest.raises(RuntimeError, match="renderer crashed"):
        composite(src, out, frames(), place)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prog.mp4"]
    with pytest.raises(InputError, match="does not fit"):
        composite(src, out, overlay(place, 1), placement(640, 480, size="90%"))


def test_the_video_carrier_band_is_hidden_when_asked(tmp_path):
    from codec.videomark.io import detect_file, embed_file
    from codec.videomark.params import embed_lines

    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=2000)
    marked = tmp_path / "marked.mp4"
    embed_file(src, marked, bytes(range(200)), preset="ultrafast")
    assert detect_file(marked)                                   # the dashes are there
    place = placement(320, 240, "bottom-right", "40%")
    band = embed_lines(240)
    out = tmp_path / "cued.mp4"
    composite(marked, out, overlay(place, 50), place, blank_top=band)
    assert detect_file(out) == []                                # and gone
    for f in list(video_frames(out, pix_fmt="gray"))[::10]:
        edge = f[band:band + 2].astype(int)                        # the two lines below the band, repeated
        for row in f[:band].astype(int):
            # within the codec's smear of this noisy picture (adjacent lines differ by ~22; the dashes by ~120)
            assert min(np.abs(row - e).mean() for e in edge) < 30
    kept = composite(marked, tmp_path / "kept.mp4", overlay(place, 50), place)
    assert kept.frames == 50 and detect_file(tmp_path / "kept.mp4")
    with pytest.raises(InputError, match="blank"):
        composite(marked, tmp_path / "bad.mp4", overlay(place, 5), place, blank_top=240)


def test_an_mkv_s_srt_track_goes_into_an_mp4_as_mp4_text_with_its_words(tmp_path):
    from encoder.mux import extract_subtitles
    src = tmp_path / "prog.mkv"
    sync_programme(src, duration_ms=2000, second_audio=False, chapters=False)
    assert probe(src).subtitle_stream(0).codec == "subrip"
    place = placement(320, 240)
    out = tmp_path / "cued.mp4"
    report = composite(src, out, overlay(place, 10), place)
    sub = [s for s in report.streams if s["kind"] == "subtitle"]
    assert sub and sub[0]["action"].startswith("converted to mov_text")
    assert probe(out).subtitle_stream(0).codec == "mov_text"
    a = extract_subtitles(src, tmp_path / "a.srt").read_text(encoding="utf-8").strip()
    b = extract_subtitles(out, tmp_path / "b.srt").read_text(encoding="utf-8").strip()
    assert a == b and "-->" in a


def test_a_container_that_cannot_hold_a_stream_is_named_in_the_error(tmp_path):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=1000, second_audio=False, subtitles_track=False, chapters=False)
    place = placement(320, 240)
    with pytest.raises(MediaError, match=r"wav muxer does not support.*\.wav container cannot hold"):
        composite(src, tmp_path / "cued.wav", overlay(place, 5), place)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prog.mp4"]
