"""Whole files through ffmpeg and libx264: small pictures, a couple of seconds."""

import av
import numpy as np
import pytest

from codec.errors import MediaError, WatermarkError
from codec.videomark import detect_file, embed_file, probe, reassemble, scan_file
from codec.videomark.io import default_repeat, read_frames
from codec.videomark.synth import write_video

pytestmark = pytest.mark.slow

KEY = b"test-key-videomark-io"
W, H = 960, 540


@pytest.fixture(scope="module")
def marked(tmp_path_factory):
    d = tmp_path_factory.mktemp("videomark")
    src, out = d / "src.mp4", d / "marked.mp4"
    write_video(src, W, H, 25, 1, 2.0, seed=1,
                encoder_args=("-c:v", "libx264", "-preset", "ultrafast", "-b:v", "3M"))
    payload = bytes(np.random.default_rng(0).integers(0, 256, 1000, dtype=np.uint8))
    rep = embed_file(src, out, payload, key=KEY, preset="ultrafast")
    return src, out, payload, rep


def test_probe_reads_size_rate_codec_and_bit_rate(marked):
    info = probe(marked[0])
    assert (info.width, info.height, info.fps_num, info.fps_den) == (W, H, 25, 1)
    assert info.codec == "h264" and info.pix_fmt == "yuv420p"
    assert 1_500_000 < info.bit_rate < 6_000_000


def test_every_frame_carries_its_packet_after_the_re_encode(marked):
    _src, out, payload, rep = marked
    assert rep.frames == 50 and rep.packets == 50 and rep.repeat == 1
    packets = detect_file(out, key=KEY)
    assert [p.counter for p in packets] == list(range(50))
    assert [p.time_ms for p in packets] == [40 * i for i in range(50)]
    chunks = [payload[i:i + 32] for i in range(0, len(payload), 32)]
    assert all(p.payload == chunks[p.counter % len(chunks)] for p in packets)
    assert reassemble(packets)[:len(payload)] == payload


def test_the_output_keeps_frames_rate_size_and_the_audio(marked):
    src, out, _payload, _rep = marked
    a, b = probe(src), probe(out)
    assert (b.width, b.height, b.fps_num, b.fps_den, b.codec) == (a.width, a.height, a.fps_num, a.fps_den, a.codec)
    assert sum(1 for _ in read_frames(out)) == 50
    def timing(path):
        with av.open(str(path)) as c:
            return [(s.type, s.start_time * s.time_base, s.duration * s.time_base, s.frames) for s in c.streams]
    assert timing(out) == timing(src)          # video and audio: same start, duration and frame count
    # the re-encode mirrors the input's bit rate (within what one-pass rate control holds)
    assert 0.5 < b.bit_rate / a.bit_rate < 2.0


def test_only_the_band_differs_from_the_source_beyond_codec_noise(marked):
    src, out, _p, _r = marked
    for (ya, ua, _va), (yb, ub, _vb) in zip(read_frames(src), read_frames(out)):
        below = np.abs(ya[24:].astype(int) - yb[24:].astype(int)).mean()
        band = np.abs(ya[:4].astype(int) - yb[:4].astype(int)).mean()
        chroma = np.abs(ua.astype(int) - ub.astype(int)).mean()
        assert below < 4 and chroma < 3 and band > 20
        break


def test_a_wrong_key_and_the_unmarked_source_give_no_packet(marked):
    src, out, _p, _r = marked
    assert detect_file(out, key=b"not the key") == []
    assert detect_file(src, key=KEY) == []


def test_above_30_fps_each_packet_spans_two_frames(tmp_path):
    src, out = tmp_path / "s50.mp4", tmp_path / "m50.mp4"
    write_video(src, W, H, 50, 1, 0.6, seed=2, audio=False,
                encoder_args=("-c:v", "libx264", "-preset", "ultrafast", "-b:v", "4M"))
    assert default_repeat(50, 1) == 2 and default_repeat(30000, 1001) == 1
    rep = embed_file(src, out, b"fifty", key=KEY, preset="ultrafast")
    assert rep.repeat == 2 and rep.packets == 15 and rep.bitrate_bps == 6400
    counters = [p.counter if p else None for _i, p in scan_file(out, KEY)]
    assert counters == [i // 2 for i in range(30)]


def test_media_errors_name_the_file(tmp_path):
    bad = tmp_path / "not-a-video.mp4"
    bad.write_bytes(b"\x00" * 1000)
    with pytest.raises(MediaError, match="not-a-video.mp4"):
        probe(bad)
    with pytest.raises(MediaError, match="missing.mp4"):
        detect_file(tmp_path / "missing.mp4")
    with pytest.raises(WatermarkError, match="overwrite"):
        embed_file(bad, bad, b"")


def test_reassemble_keeps_counter_order_drops_repeats_and_follows_the_wrap():
    from codec.videomark import DetectedPacket
    def pk(c, data):
        return DetectedPacket(data, c, 1.0, 0, 200.0)
    seq = [pk(65534, b"a"), pk(65534, b"a"), pk(65535, b"b"), pk(0, b"c"), pk(1, b"d"), pk(0, b"c")]
    assert reassemble(seq) == b"abcd"


def test_payload_sources_bytes_once_function_and_iterable():
    from codec.videomark.io import _payload_fn
    once = _payload_fn(b"x" * 40, loop=False)
    assert [once(k) for k in range(3)] == [b"x" * 32, b"x" * 8, None]
    looped = _payload_fn(b"ab", loop=True)
    assert looped(5) == b"ab"
    it = _payload_fn(iter([b"1", b"2"]), loop=False)
    assert [it(0), it(1), it(2)] == [b"1", b"2", None]
    assert _payload_fn(lambda k: bytes([k]), loop=False)(7) == b"\x07"


def test_a_transport_stream_keeps_its_audio_video_offset(marked, tmp_path):
    from codec.media import run_ffmpeg
    ts, out = tmp_path / "in.ts", tmp_path / "out.ts"
    run_ffmpeg(["-i", str(marked[0]), "-c", "copy", "-f", "mpegts", str(ts)], "remux to TS")
    embed_file(ts, out, b"ts", key=KEY, preset="ultrafast")

    def offset(path):
        with av.open(str(path)) as c:
            v, a = c.streams.video[0], c.streams.audio[0]
            return float(v.start_time * v.time_base - a.start_time * a.time_base)
    assert probe(ts).start_ms > 0
    assert abs(offset(out) - offset(ts)) < 0.002
    assert len(detect_file(out, key=KEY)) == 50


def test_a_flat_slate_at_a_few_kbit_s_keeps_every_packet(tmp_path, colour="black"):
    # a slate's own encode runs at a few kbit/s; mirrored, it starved the band (0 frames read)
    import subprocess
    from codec.media import ffmpeg_exe
    from codec.videomark.params import min_bit_rate
    src, out = tmp_path / "slate.mp4", tmp_path / "marked.mp4"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    f"color=c={colour}:s=640x360:r=25:d=2", "-c:v", "libx264", "-preset", "ultrafast",
                    "-pix_fmt", "yuv420p", str(src)], check=True)
    assert probe(src).bit_rate < 20_000
    rep = embed_file(src, out, bytes(range(256)) * 4, key=KEY, preset="ultrafast")
    assert int(rep.encoder_args[rep.encoder_args.index("-b:v:0") + 1]) == min_bit_rate(640, 360, 25)
    assert len(detect_file(out, key=KEY)) == rep.frames == 50
