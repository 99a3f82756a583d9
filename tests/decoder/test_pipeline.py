"""decoder.pipeline: carrier bytes to timed packets, both carriers into one score, the whole decode."""

from __future__ import annotations

import subprocess
import wave

import numpy as np
import pytest

from codec.audiomark import AudioModem
from codec.errors import WatermarkError
from codec.media import ffmpeg_exe
from codec.score import Score
from codec.stream import packet, scheduler
from codec.stream.scheduler import StreamConfig
from decoder import pipeline
from decoder.pipeline import DecodeOptions, Received, decode, gaps, reassemble, split_timed


def _score(text: str, start: int = 900) -> Score:
    from encoder.timing import score_text
    return score_text(text, start_ms=start, tail_ms=700)


TEXT = "Bonjour à tous. Ce soir, la météo reste capricieuse sur une grande partie du pays."


@pytest.fixture(scope="module")
def stream():
    sc = _score(TEXT)
    outs = scheduler.build(sc, StreamConfig(), rate_bps=233.0)
    return sc, outs


def _key_tuples(s: Score):
    return [(k.shape, k.placement, k.kind) for k in s.keys]


def _max_time_error(a: Score, b: Score) -> int:
    f = ("shape_onset_ms", "shape_target_ms", "shape_offset_ms", "placement_onset_ms", "placement_target_ms",
         "placement_offset_ms")
    return max(abs(getattr(x, n) - getattr(y, n)) for x, y in zip(a.keys, b.keys) for n in f)


def test_split_timed_gives_each_packet_the_time_of_its_last_byte_and_survives_a_lost_frame(stream):
    _, outs = stream
    data = scheduler.to_bytes(outs)
    chunks = [(100 * i, data[j:j + 28]) for i, j in enumerate(range(0, len(data), 28))]
    pk, damaged = split_timed(chunks)
    assert [p.to_bytes() for _, p in pk] == [o.data for o in outs] and damaged == 0
    ends = np.cumsum([len(o.data) for o in outs])
    assert [t for t, _ in pk] == [100 * ((e - 1) // 28) for e in ends]
    # one frame lost: the packets it touched go, the others stay, with their times
    lost = 3
    pk2, damaged2 = split_timed(chunks[:lost] + chunks[lost + 1:])
    touched = {i for i, e in enumerate(ends) if (e - len(outs[i].data)) < 28 * (lost + 1) and e > 28 * lost}
    kept = [o.data for i, o in enumerate(outs) if i not in touched]
    assert [p.to_bytes() for _, p in pk2] == kept
    assert damaged2 >= 1


def test_both_carriers_give_one_score_and_the_video_fills_what_the_audio_lost(stream):
    sc, outs = stream
    data = [o.data for o in outs if o.pkt.ptype in (packet.T_K, packet.T_PARITY)]
    pk = [(i * 500, packet.parse(d)) for i, d in enumerate(data)]
    audio = Received("audio", packets=[x for i, x in enumerate(pk) if i % 4 != 1])   # a quarter lost
    video = Received("video", packets=[(t + 40, p) for t, p in pk])
    only_audio = reassemble([Received("audio", packets=[x for i, x in enumerate(pk) if i % 4 != 1 or
                                                        x[1].ptype == packet.T_PARITY])])
    k = reassemble([audio, video])[packet.T_K]
    got = k.score()
    assert _key_tuples(got) == _key_tuples(sc) and _max_time_error(got, sc) <= 5
    assert k.report.duplicates > 0
    assert only_audio[packet.T_K].score().keys            # the FEC alone restores some of it


def test_gaps_are_the_stretches_without_key_gestures(stream):
    sc, _ = stream
    g = gaps(sc, sc.duration_ms + 10000)
    assert g and g[-1][1] == sc.duration_ms + 10000 and g[-1][1] - g[-1][0] >= 10000
    assert all(b - a >= pipeline.GAP_MS for a, b in g)


def _ffmpeg(*args):
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *args], check=True)


def _noise(seconds: float, sr: int = 48000, seed: int = 9) -> np.ndarray:
    g = np.random.default_rng(seed)
    x = g.standard_normal((int(seconds * sr), 2)) * 0.08
    k = np.ones(7) / 7
    return np.stack([np.convolve(x[:, c], k, "same") for c in range(2)], 1).astype(np.float32)


def _write_wav(path, x, sr=48000):
    with wave.open(str(path), "wb") as w:
        w.setnchannels(x.shape[1])
        w.setsampwidth(2)
        w.setframerate(sr)
        w.writeframes((np.clip(x, -1, 1) * 32767).astype("<i2").tobytes())


def _marked_wav(stream, wav):
    """The stream's packets in the audio carrier's usable slots of a noise bed (codec.audiomark alone,
    not the encoder); (the WAV, its seconds)."""
    sc, outs = stream
    data = scheduler.to_bytes(outs)
    dur = max(12.0, sc.duration_ms / 1000 + 2)
    x = _noise(dur)
    m = AudioModem(48000)
    prof = m.capacity(x)
    slots = [s for s, u in zip(prof.slot_starts, prof.usable) if u]
    chunks = [data[i:i + 28] for i in range(0, len(data), 28)]
    assert len(chunks) <= len(slots)
    _write_wav(wav, m.embed_frames(x, list(zip(slots, chunks))))
    return wav, dur


@pytest.mark.slow
def test_decode_reads_a_stream_marked_by_the_codec_alone_and_draws_the_cuer(stream, tmp_path):
    """Marked here with codec.audiomark directly (not the encoder), through AAC: the keys come back."""
    sc, _ = stream
    wav, dur = _marked_wav(stream, tmp_path / "a.wav")
    src = tmp_path / "marked.mp4"
    _ffmpeg("-f", "lavfi", "-i", f"testsrc=size=192x108:rate=25:duration={dur}", "-i", str(wav),
            "-c:v", "libx264", "-preset", "ultrafast", "-c:a", "aac", "-b:a", "128k", "-shortest", str(src))
    out = tmp_path / "cued.mp4"
    rep, got = decode(src, out, DecodeOptions(carriers=("audio",)), score_out=tmp_path / "s.json")
    assert _key_tuples(got) == _key_tuples(sc) and _max_time_error(got, sc) <= 5
    assert rep.layers_seen == ["K"] and rep.cuer_from.startswith("resynthesized")
    assert rep.K.lost == 0
    assert Score.load(tmp_path / "s.json").keys == got.keys
    from codec.probe import probe
    from codec.mediaread import video_frames
    info = probe(out)
    assert info.audio and info.video
    # the cuer is drawn bottom right: that corner differs from the programme's, the top left does not
    a = next(iter(video_frames(src, pix_fmt="rgb24", start_ms=3000))).astype(int)
    b = next(iter(video_frames(out, pix_fmt="rgb24", start_ms=3000))).astype(int)
    assert np.abs(a[-30:, -25:] - b[-30:, -25:]).mean() > 10 > np.abs(a[:40, :60] - b[:40, :60]).mean()


@pytest.mark.slow
def test_decode_says_so_when_the_programme_is_not_marked(tmp_path):
    src = tmp_path / "plain.mp4"
    _write_wav(tmp_path / "n.wav", _noise(4))
    _ffmpeg("-f", "lavfi", "-i", "testsrc=size=160x90:rate=25:duration=4", "-i", str(tmp_path / "n.wav"),
            "-c:v", "libx264", "-preset", "ultrafast", "-c:a", "aac", "-shortest", str(src))
    with pytest.raises(WatermarkError, match="not marked"):
        decode(src, tmp_path / "out.mp4")
    assert not (tmp_path / "out.mp4").exists()


@pytest.mark.slow
def test_cuer_track_is_the_encoders_synthesis_cut_or_held_to_length_and_at_rest_without_keys():
    from codec.cuer import models
    from codec.synth import Synthesizer
    from decoder.pipeline import cuer_track
    sc = _score(TEXT)
    synth = Synthesizer(models.load())
    x = cuer_track(sc, 25, synthesizer=synth)
    assert x.shape[1] == 29 and np.isfinite(x).all()
    assert len(x) >= sc.duration_ms * 25 // 1000
    # the same as the encoder's own synthesizer (what it would have sent in the P layer)
    ref = synth.synthesize(sc, fps=25, end_ms=sc.duration_ms).params
    assert np.array_equal(x, ref)
    longer = cuer_track(sc, 25, len(x) + 30, synthesizer=synth)
    assert np.array_equal(longer[:len(x)], x) and (longer[len(x):] == x[-1]).all()
    assert np.array_equal(cuer_track(sc, 25, 40, synthesizer=synth), x[:40])
    # the hand moves while cueing; without keys it stays at rest, the face neutral
    assert np.ptp(x[:, :5], axis=0).max() > 1.0
    rest = cuer_track(Score(), 25, 10)
    assert rest.shape == (10, 29) and np.ptp(rest, axis=0).max() == 0


def test_decode_of_sound_alone_says_how_to_read_its_stream_and_which_carrier_is_missing(tmp_path):
    from codec.errors import MediaError
    wav = tmp_path / "sound.wav"
    _write_wav(wav, _noise(3))
    with pytest.raises(MediaError, match=r"no picture to draw the cuer on.*--score"):
        decode(wav, tmp_path / "out.mp4")
    with pytest.raises(MediaError, match="has no video track to read"):
        decode(wav, None, DecodeOptions(carriers=("video",), render=False))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sound.wav"]


@pytest.mark.slow
def test_a_recording_cut_short_is_decoded_as_far_as_it_goes_and_says_so(stream, tmp_path):
    wav, dur = _marked_wav(stream, tmp_path / "a.wav")
    whole = tmp_path / "whole.mp4"                      # index first: what a recorder cut short leaves
    _ffmpeg("-f", "lavfi", "-i", f"testsrc=size=192x108:rate=25:duration={dur}", "-i", str(wav),
            "-c:v", "libx264", "-preset", "ultrafast", "-c:a", "aac", "-b:a", "128k", "-shortest",
            "-movflags", "+faststart", str(whole))
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size * 3 // 4])
    rep, got = decode(cut, tmp_path / "cued.mp4", DecodeOptions(carriers=("audio",)))
    assert rep.warnings and "truncated" in rep.warnings[0] and "decoded up to there" in rep.warnings[0]
    assert rep.duration_ms < dur * 1000 - 1500
    assert got.keys and (tmp_path / "cued.mp4").exists()


def test_require_mac_refusals_are_reported_apart_from_losses_for_each_layer(stream):
    sc, _ = stream
    outs = scheduler.build(sc, StreamConfig(mac_key=b"the broadcaster's key"), rate_bps=233.0)
    pk = [(i * 500, packet.parse(o.data)) for i, o in enumerate(outs)]
    n_k = sum(p.ptype == packet.T_K for _, p in pk)
    for key, refused in ((b"the broadcaster's key", 0), (b"somebody else's key", n_k)):
        k = reassemble([Received("audio", packets=pk)], key, require_mac=True)[packet.T_K]
        got = k.score()
        rep = pipeline._layer_report(k, packet.T_K)
        assert rep["mac_rejected"] == refused and rep["lost"] == 0
        assert rep["mac_groups"]["ok" if not refused else "failed"] > 0
        assert (len(got.keys) == len(sc.keys)) if not refused else not got.keys


def test_no_decoded_window_passes_the_end_of_the_recording():
    sc = _score(TEXT, start=30_000)                 # speech from 30 s on
    pk = [(i * 500, packet.parse(o.data)) for i, o in enumerate(scheduler.build(sc, StreamConfig(), 4000))]
    whole = reassemble([Received("audio", packets=pk)])[packet.T_K]
    assert len(whole.score().keys) == len(sc.keys)
    cut = reassemble([Received("audio", packets=pk)], end_ms=5_000)[packet.T_K]   # a recording of 5 s
    got = cut.score()
    assert not got.phonemes and got.duration_ms <= 5_000 + 11_000
    n = sum(p.ptype == packet.T_K for _, p in pk)
    assert cut.report.rejections == {"K time": n} and cut.report.lost == 0


@pytest.mark.slow
def test_a_master_with_one_mono_track_per_channel_is_read_in_the_mix_it_was_marked_in(tmp_path):
    """The front pair and centre tracks marked as one (encoder) are read as one (decoder), not the centre's
    track alone, whose own sound the mark was not shaped on."""
    from codec.probe import carrier_mix_of, carrier_tracks, probe
    from encoder.pipeline import audio_capacity, carrier_blocks, marked_audio
    sr, n = 48000, 48000 * 12
    g = np.random.default_rng(4)
    t = np.arange(n) / sr
    bed = np.convolve(g.standard_normal(n) * 0.1, np.ones(9) / 9, "same") * (0.6 + 0.4 * np.sin(2 * np.pi * 0.7 * t))
    voice = g.standard_normal(n) * 0.05 * (np.sin(2 * np.pi * 3.1 * t) > 0.3)          # the centre: bursts
    x = np.stack([bed, np.roll(bed, 480), voice, 0.3 * bed], 1).astype(np.float32)   # FL FR FC LFE
    raw = [tmp_path / f"c{k}.f32" for k in range(4)]
    cmd = [ffmpeg_exe(), "-v", "error", "-y"]
    for k, (lab, p) in enumerate(zip(("FL", "FR", "FC", "LFE"), raw)):
        x[:, k].astype("<f4").tofile(p)
        cmd += ["-f", "f32le", "-ar", str(sr), "-ch_layout", lab, "-i", str(p)]
    src = tmp_path / "master.mov"
    subprocess.run(cmd + [a for k in range(4) for a in ("-map", f"{k}:a")] + ["-c:a", "pcm_f32le", str(src)],
                   check=True)
    info = probe(src)
    tracks, names = carrier_tracks(info, 2)
    assert tracks == [0, 1, 2] and names == ("FL", "FR", "FC")
    mix = carrier_mix_of(info, tracks, names)
    m = AudioModem(sr)
    starts, usable, _ = audio_capacity(carrier_blocks(iter([x[:, :3]]), mix), 1, m)
    frames = {s: g.integers(0, 256, 12).astype(np.uint8).tobytes() for s, u in zip(starts, usable) if u}
    y = np.concatenate(list(marked_audio(iter([x[:, :3]]), 3, m, frames, mix)))
    cmd = [ffmpeg_exe(), "-v", "error", "-y"]
    for k, lab in enumerate(("FL", "FR", "FC", "LFE")):
        (y[:, k] if k < 3 else x[:, 3]).astype("<f4").tofile(raw[k])
        cmd += ["-f", "f32le", "-ar", str(sr), "-ch_layout", lab, "-i", str(raw[k])]
    out = tmp_path / "marked.mov"
    subprocess.run(cmd + [a for k in range(4) for a in ("-map", f"{k}:a")] + ["-c:a", "pcm_f32le", str(out)],
                   check=True)
    r = pipeline.read_audio_carrier(out, probe(out), DecodeOptions(audio_stream=2))
    assert len(frames) >= 5 and r.frames >= len(frames)
