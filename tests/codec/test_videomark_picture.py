"""codec.videomark.picture and conv: the carrier hidden in the picture's low-frequency luma.

Small pictures (480x270), a few packets, through real ffmpeg H.264."""

import subprocess

import numpy as np
import pytest

from codec.media import ffmpeg_exe
from codec.videomark import conv
from codec.videomark import picture as PC
from codec.videomark.io import read_frames

KEY = b"test-key-picture-carrier"
W, H = 480, 270


def _textured(n: int, seed: int = 0, w: int = W, h: int = H):
    """A 1/f random field under a slow pan, with grain (photograph-like statistics)."""
    g = np.random.default_rng(seed)
    Hh, Ww = h + 8, w + 4 * n + 8
    fy, fx = np.fft.fftfreq(Hh)[:, None], np.fft.rfftfreq(Ww)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1
    field = np.fft.irfft2(np.exp(1j * g.uniform(0, 6.3, f.shape)) / f, s=(Hh, Ww))
    field = 120 + 40 * (field - field.mean()) / field.std()
    for i in range(n):
        y = field[4:4 + h, 2 * i:2 * i + w] + g.normal(0, 2, (h, w))
        yield np.clip(y, 16, 235).astype(np.uint8)


def _mark(frames, key=KEY, fps=25):
    m = PC.PictureModem(W, H, fps, 1, key)
    g = np.random.default_rng(5)
    pays = [g.bytes(PC.PAYLOAD_BYTES) for _ in range(8)]
    frames, n, out = list(frames), m.packet_frames(), []
    for k in range(0, len(frames), n):
        out += m.embed_packet(frames[k:k + n], pays[k // n], k // n)
    return out, pays


def _x264(frames, path, *args, vf=None):
    cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "yuv420p",
           "-s", f"{W}x{H}", "-r", "25", "-i", "-", *(["-vf", vf] if vf else []), "-c:v", "libx264", "-preset",
           "ultrafast", *args, "-pix_fmt", "yuv420p", str(path)]
    chroma = bytes(W * H // 2 * [128])                       # 4:2:0 limited range, as a programme comes
    subprocess.run(cmd, input=b"".join(f.tobytes() + chroma for f in frames), check=True)
    return [np.ascontiguousarray(y) for y, _u, _v in read_frames(path)]


def _read(frames, key=KEY, w=W, h=H):
    rx = PC.PictureReceiver(PC.PictureModem(w, h, 25, 1, key))
    return [p for y in frames for p in rx.push(y)]


def test_the_convolutional_code_corrects_scattered_errors_and_erasures():
    g = np.random.default_rng(1)
    bits = g.integers(0, 2, PC.INFO_BITS)
    c = conv.encode(bits)
    assert len(c) == PC.CODED_BITS
    soft = 1.0 - 2 * c
    soft[g.choice(len(c), 6, replace=False)] *= -1           # 1.6 % of the coded bits wrong
    soft[g.choice(len(c), 40, replace=False)] = 0            # 10 % erased
    got, _ = conv.decode(soft)
    assert np.array_equal(got, bits)
    batch, _ = conv.decode(np.stack([soft, 1.0 - 2 * c]))
    assert np.array_equal(batch[0], bits) and np.array_equal(batch[1], bits)


@pytest.mark.slow
def test_packets_survive_an_h264_encode_and_a_wrong_key_reads_none(tmp_path):
    marked, pays = _mark(_textured(50))
    dec = _x264(marked, tmp_path / "m.mp4", "-crf", "12")
    got = _read(dec)
    assert [(p.counter, p.payload) for p in got] == [(k, pays[k]) for k in range(2)]
    assert _read(dec, key=b"another key") == []


def test_a_flat_slate_is_left_exactly_as_it_was():
    slate = [np.full((H, W), v, np.uint8) for v in (40, 40, 128, 200)]
    marked, _ = _mark(slate)
    assert all(np.array_equal(a, b) for a, b in zip(slate, marked))


def test_the_mark_is_small_and_changes_less_than_the_picture_from_frame_to_frame():
    frames = list(_textured(30, seed=3))
    marked, _ = _mark(frames)
    d = [m.astype(np.int16) - f for m, f in zip(marked, frames)]
    assert max(np.abs(x).max() for x in d) <= PC.STEP + 2                   # a few luma levels at most
    own = np.mean([np.abs(b.astype(np.int16) - a).mean() for a, b in zip(frames, frames[1:])])
    mark = np.mean([np.abs(b - a).mean() for a, b in zip(d, d[1:])])
    assert mark < 0.5 * own


def test_on_a_still_picture_the_mark_stands_still_within_a_packet():
    still = [next(_textured(1, seed=6))] * 30
    marked, _ = _mark(still)
    ramp = PC.RAMP_FRAMES                                                    # frames the mark takes to settle
    assert all(np.array_equal(marked[ramp], m) for m in marked[ramp:PC.FRAMES_PER_PACKET])
    assert not np.array_equal(marked[PC.FRAMES_PER_PACKET + ramp], marked[ramp])   # the next packet moves it


@pytest.mark.slow
def test_a_letterboxed_copy_is_read_through_its_black_bars(tmp_path):
    marked, pays = _mark(_textured(50, seed=4))
    dec = _x264(marked, tmp_path / "lb.mp4", "-crf", "12", vf=f"scale={W}:{H * 3 // 4},pad={W}:{H}:0:{H // 8}")
    got = _read(dec)
    assert [p.counter for p in got] == [0, 1] and all(p.payload == pays[p.counter] for p in got)


def test_active_box_finds_letterbox_and_pillarbox_bars():
    y = np.full((H, W), 16, np.uint8)
    y[H // 8:H - H // 8] = next(_textured(1))[H // 8:H - H // 8]
    x0, x1, y0, y1 = PC.active_box(y)
    assert (x0, x1) == (0.0, 1.0) and abs(y0 - 0.125) < 0.02 and abs(y1 - 0.875) < 0.02
    assert PC.active_box(y.T.copy())[0] == pytest.approx(0.125, abs=0.02)


def test_a_flat_sky_over_a_textured_ground_is_left_untouched_away_from_the_ground():
    # the mark of the textured cells fades out within a cell or two of the flat ones
    frames = []
    for y in _textured(25, seed=8):
        y = y.copy()
        y[:H // 2] = np.linspace(170, 140, H // 2)[:, None].astype(np.uint8)      # a smooth sky
        frames.append(y)
    marked, _ = _mark(frames)
    cell = H // PC.GY
    assert all(np.array_equal(m[:H // 2 - 2 * cell], f[:H // 2 - 2 * cell]) for m, f in zip(marked, frames))
    assert any(not np.array_equal(m[H // 2:], f[H // 2:]) for m, f in zip(marked, frames))
