"""encoder.pipeline: placement into carrier slots, chunked audio marking, the job's failure modes."""

from __future__ import annotations

import hashlib
import subprocess

import numpy as np
import pytest

from codec import rng
from codec.audiomark import AudioModem
from codec.errors import InputError, MediaError
from codec.media import ffmpeg_exe
from codec.stream import packet
from codec.stream.packet import Packet
from codec.stream.scheduler import Out
from encoder import pipeline
from codec.stream.scheduler import place_slots as place
from encoder.pipeline import EncodeOptions, Slot, audio_capacity, marked_audio


def _outs(n: int, size: int, every_ms: int, lookahead: int = 1000, seed: int = 0) -> list[Out]:
    g = np.random.default_rng(seed)
    outs = []
    for i in range(n):
        t = 2000 + i * every_ms
        p = Packet(packet.T_K, i % 256, packet.time_field(t), g.integers(0, 256, size).astype(np.uint8).tobytes(), 0)
        outs.append(Out(p, p.to_bytes(), packet.T_K, t, t - lookahead))
    return outs


def _slots(n: int, ms: int = 960, cap: int = 28, skip=()) -> list[Slot]:
    return [Slot(i * ms, (i + 1) * ms, cap) for i in range(n) if i not in skip]


def test_place_sends_every_packet_by_its_deadline_when_the_carrier_has_room():
    outs = _outs(20, 12, 1250)                 # 19-byte packets every 1.25 s: 122 bit/s
    frames, placed = place(outs, _slots(40, skip={3, 10, 11}))
    assert all(p.arrival_ms is not None and p.arrival_ms <= p.out.deadline_ms for p in placed)
    # the frames, concatenated, are the packets back to back in transmission order
    assert b"".join(frames) == b"".join(o.data for o in outs)
    assert all(len(f) <= 28 for f in frames)


def test_place_sends_as_late_as_the_deadlines_allow():
    outs = _outs(3, 20, 1250)
    frames, placed = place(outs, _slots(40))
    # nothing is sent long before it is needed: the last packet goes in the slot just before its deadline
    last = placed[-1]
    assert last.out.deadline_ms - 960 < last.arrival_ms <= last.out.deadline_ms
    assert not any(frames[20:])


def test_place_reports_late_and_never_sent_packets_when_capacity_runs_out():
    outs = _outs(30, 40, 500)                  # 40 bytes every 0.5 s: 640 bit/s on a 233 bit/s carrier
    frames, placed = place(outs, _slots(12))
    assert any(p.late for p in placed)
    never = [p for p in placed if p.arrival_ms is None]
    assert never and all(p.undelivered for p in never)
    sent = [p.out.data for p in placed if p.arrival_ms is not None]
    assert b"".join(frames) == b"".join(sent)
    assert sum(map(len, frames)) <= 12 * 28


def test_merge_by_deadline_keeps_each_layer_in_order():
    a, b = _outs(5, 10, 700, seed=1), _outs(7, 10, 400, seed=2)
    m = pipeline.merge_by_deadline(a, b)
    assert [o for o in m if o in a] == a and [o for o in m if o in b] == b
    assert [o.deadline_ms for o in m] == sorted(o.deadline_ms for o in m)


def _programme_audio(seconds: float, sr: int, seed: int = 3) -> np.ndarray:
    """Band-limited noise with a syllable-like envelope and a quiet stretch: music-bed-like, not white."""
    g = np.random.default_rng(seed)
    n = int(seconds * sr)
    x = g.standard_normal((n, 2)) * 0.1
    k = np.ones(9) / 9
    x = np.stack([np.convolve(x[:, c], k, "same") for c in range(2)], 1)
    t = np.arange(n) / sr
    env = 0.55 + 0.45 * np.sin(2 * np.pi * 3.7 * t) ** 2
    env[int(0.4 * n):int(0.5 * n)] = 1e-4            # a near-silent stretch carries nothing
    return (x * env[:, None]).astype(np.float32)


def _blocks(x: np.ndarray, n: int = 30000):
    for i in range(0, len(x), n):
        yield x[i:i + n]


@pytest.mark.slow
@pytest.mark.parametrize("sr", [48000, 44100])
def test_marked_audio_chunk_by_chunk_is_the_whole_track_embedding(sr, monkeypatch):
    monkeypatch.setattr(pipeline, "CHUNK_SLOTS", 5)
    x = _programme_audio(14, sr)
    m = AudioModem(sr)
    prof = m.capacity(x)
    starts, nbytes, n = audio_capacity(_blocks(x), 2, m)
    assert n == len(x)
    assert starts == prof.slot_starts and nbytes == prof.slot_bytes
    assert not all(nbytes)                           # the quiet stretch is found
    g = np.random.default_rng(5)
    frames = {s: g.integers(0, 256, int(g.integers(1, b + 1))).astype(np.uint8).tobytes()
              for s, b in zip(starts, nbytes) if b}
    y = np.concatenate(list(marked_audio(_blocks(x), 2, m, frames)))
    ref = m.embed_frames(x, sorted(frames.items()))
    assert y.shape == x.shape and y.dtype == np.float32
    mark, err = ref - x, y - ref
    assert np.sqrt(np.mean(err ** 2)) < 1e-3 * np.sqrt(np.mean(mark ** 2))
    got = {f.start_sample: f.payload for f in m.detect(y)}
    assert got == frames


@pytest.mark.slow
def test_free_slots_carry_beacons_a_receiver_locks_on(monkeypatch):
    monkeypatch.setattr(pipeline, "CHUNK_SLOTS", 5)
    x = _programme_audio(14, 48000)
    m = AudioModem(48000)
    starts, nbytes, _ = audio_capacity(_blocks(x), 2, m)
    usable = [b >= 20 for b in nbytes]
    g = np.random.default_rng(6)
    data = {s: g.integers(0, 256, 20).astype(np.uint8).tobytes() for k, s in enumerate(starts) if usable[k] and k % 3 == 0}
    frames = {s: data.get(s, b"") for s in starts}             # as the encoder sends them
    y = np.concatenate(list(marked_audio(_blocks(x), 2, m, frames)))
    found = {f.start_sample: f.payload for f in m.detect(y)}
    assert {s: p for s, p in found.items() if p} == data           # the bytes, exactly
    beacons = {s for s, p in found.items() if not p}
    free_usable = {s for k, s in enumerate(starts) if usable[k] and s not in data}
    assert beacons >= free_usable and not beacons & set(data)     # and a beacon in every free slot


@pytest.mark.slow
def test_a_5_1_track_is_marked_in_its_downmix_on_the_centre_and_front_pair_only(monkeypatch):
    from dataclasses import replace
    from codec.probe import StreamInfo, carrier_mix
    from encoder.pipeline import carrier_blocks
    monkeypatch.setattr(pipeline, "CHUNK_SLOTS", 5)
    st = _programme_audio(14, 48000)
    g = np.random.default_rng(8)
    x = np.zeros((len(st), 6), np.float32)          # FL FR FC LFE BL BR: speech-like in C, bed elsewhere
    x[:, 2] = st[:, 0]
    x[:, [0, 1, 4, 5]] = 0.3 * st[:, [1, 1, 1, 1]] * g.uniform(0.5, 1, 4)
    x[:, 3] = 0.1 * st[:, 1]
    s = StreamInfo(1, "audio", 0, "aac", channels=6, layout="5.1",
                   channel_names=("FL", "FR", "FC", "LFE", "BL", "BR"))
    mix = carrier_mix(s)
    assert mix.gains[[3, 4, 5]].tolist() == [0, 0, 0] and (mix.gains[:3] > 0).all()
    m = AudioModem(48000)
    starts, nbytes, _ = audio_capacity(carrier_blocks(_blocks(x), mix), 1, m)
    frames = {s: g.integers(0, 256, 20).astype(np.uint8).tobytes() for s, b in zip(starts, nbytes) if b >= 20}
    y = np.concatenate(list(marked_audio(_blocks(x), 6, m, frames, mix)))
    assert np.array_equal(y[:, 3:], x[:, 3:])                   # LFE and surrounds untouched
    as_read = y @ mix.weights                                   # a decoder reading the 5.1 file
    assert {f.start_sample: f.payload for f in m.detect(as_read)} == frames
    # the stereo downmix a box makes (Lo = L + .707 C + .707 Ls), read as a stereo track is: its mean
    lo = y[:, 0] + 0.7071 * y[:, 2] + 0.7071 * y[:, 4]
    ro = y[:, 1] + 0.7071 * y[:, 2] + 0.7071 * y[:, 5]
    stereo = np.stack([lo, ro], 1) / (1 + 2 * 0.7071)
    assert {f.start_sample: f.payload for f in m.detect(stereo)} == frames
    assert carrier_mix(replace(s, channels=2, layout="stereo", channel_names=("FL", "FR"))) is None


def _ffmpeg(*args):
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *args], check=True)


SRT = "1\n00:00:00,500 --> 00:00:03,500\nBonjour à tous, il fait beau.\n\n"


def test_encode_refuses_a_programme_without_audio_and_writes_nothing(tmp_path):
    src = tmp_path / "silent-film.mp4"
    _ffmpeg("-f", "lavfi", "-i", "testsrc=size=160x90:rate=25:duration=2", "-c:v", "libx264", "-preset",
            "ultrafast", str(src))
    subs = tmp_path / "s.srt"
    subs.write_text(SRT, encoding="utf-8")
    out = tmp_path / "out.mp4"
    with pytest.raises(MediaError, match="no audio track"):
        pipeline.encode(src, out, subs)
    assert set(tmp_path.iterdir()) == {src, subs}


def test_encode_options_refuse_unknown_carriers():
    with pytest.raises(InputError, match="carriers"):
        EncodeOptions(carriers=("audio", "radio")).check()
    with pytest.raises(InputError, match="audio carrier"):
        EncodeOptions(carriers=("video",)).check()


@pytest.mark.slow
def test_an_interrupted_encode_leaves_nothing_under_the_final_name_and_the_input_as_it_was(tmp_path, monkeypatch):
    src = tmp_path / "prog.mp4"
    _ffmpeg("-f", "lavfi", "-i", "testsrc=size=160x90:rate=25:duration=5", "-f", "lavfi", "-i",
            "anoisesrc=color=pink:amplitude=0.2:duration=5:sample_rate=48000", "-ac", "2",
            "-c:v", "libx264", "-preset", "ultrafast", "-c:a", "aac", "-b:a", "128k", "-shortest", str(src))
    subs = tmp_path / "s.srt"
    subs.write_text(SRT, encoding="utf-8")
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    out = tmp_path / "prog.cs.mp4"

    def boom(self, audio, frames):
        raise KeyboardInterrupt

    monkeypatch.setattr(AudioModem, "embed_frames", boom)
    with pytest.raises(KeyboardInterrupt):
        pipeline.encode(src, out, subs, EncodeOptions(vad="energy"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prog.mp4", "s.srt"]
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before


def test_p_rate_follows_the_picture():
    assert pipeline.p_rate_for(25, 1) == 25
    assert pipeline.p_rate_for(30000, 1001) == 30
    assert pipeline.p_rate_for(50, 1) == 50
    assert pipeline.p_rate_for(24000, 1001) == 24


def _text_score(text: str):
    from encoder.timing import score_text
    return score_text(text, start_ms=3000, tail_ms=3000)


def test_a_thin_audio_carrier_gets_longer_windows_and_every_key_on_air():
    sc = _text_score("Des orages sont attendus dans le sud-ouest dès demain matin. "
                     "À Lyon, les habitants ont découvert la nouvelle ligne de tramway. "
                     "Elle relie la gare au quartier de la Confluence en douze minutes. "
                     "En sport, l'équipe de France de handball s'est qualifiée pour la finale.")
    n = sc.duration_ms // 960 + 1
    thin = _slots(n, skip={i for i in range(n) if i % 3})           # one slot in three: ~78 bit/s
    cfg = EncodeOptions().stream
    plain = place(pipeline.build_streams(sc, None, cfg, 25)[0], thin)[1]
    # the default settings do not fit: key windows never go on air
    assert any(p.arrival_ms is None for p in plain if p.out.pkt.ptype == packet.T_K)
    c, outs, placed, frames, bad = pipeline.fit_k_to_audio(sc, cfg, thin)
    assert c.window_ms > cfg.window_ms
    arrived = pipeline._arrivals(placed)
    assert all(arrived[w.t_ms] is not None for w in pipeline.klayer.split_score(sc, c.window_ms))
    wide = _slots(n)                                                 # a full carrier: the defaults stay
    assert pipeline.fit_k_to_audio(sc, cfg, wide)[0] == cfg


def _noise_programme(path, seconds: int = 5, size: str = "160x90", video: bool = True):
    args = ["-f", "lavfi", "-i", f"anoisesrc=color=pink:amplitude=0.2:duration={seconds}:sample_rate=48000"]
    if video:
        args = ["-f", "lavfi", "-i", f"testsrc=size={size}:rate=25:duration={seconds}", *args,
                "-c:v", "libx264", "-preset", "ultrafast"]
    _ffmpeg(*args, "-ac", "2", "-c:a", "aac", "-b:a", "128k", "-shortest", str(path))
    return path


@pytest.mark.slow
def test_encode_reports_skipped_cues_and_cues_after_the_programme_ends(tmp_path, monkeypatch):
    src = _noise_programme(tmp_path / "prog.mp4")
    subs = tmp_path / "s.srt"
    subs.write_text(SRT + "2\n00:0x:02,000 --> 00:00:03,000\nCe texte a une heure illisible.\n\n"
                    "3\n00:00:07,000 --> 00:00:09,000\nAu revoir et à demain.\n", encoding="utf-8")
    from encoder import timing
    timed = []
    real = timing.score_analysis
    monkeypatch.setattr(timing, "score_analysis", lambda a, *x, **k: timed.append(len(a.cues)) or real(a, *x, **k))
    report, score = pipeline.encode(src, tmp_path / "out.mp4", subs, EncodeOptions(vad="energy"))
    w = report.warnings
    assert any("cue 2" in x and "illisible" in x for x in w), w          # the file's own defects are told
    assert any("after the end of the programme" in x and "cue 3" in x and "demain" in x for x in w), w
    # and what the warning says is so: cue 3 is not timed, not in the score, not on air
    assert timed == [1] and [c.index for c in score.cues] == [1] and report.cues == 1
    assert all(p.start_ms < 5000 for p in score.phonemes)


@pytest.mark.slow
def test_encode_names_the_programme_s_own_subtitle_track_in_its_warnings(tmp_path):
    src = _noise_programme(tmp_path / "prog.mkv")
    srt = tmp_path / "in.srt"
    srt.write_text(SRT + "2\n00:00:02,000 --> 00:00:02,000\nDe rien.\n", encoding="utf-8")
    with_track = tmp_path / "with-track.mkv"
    _ffmpeg("-i", str(src), "-i", str(srt), "-map", "0", "-map", "1", "-c", "copy", str(with_track))
    report, _ = pipeline.encode(with_track, tmp_path / "out.mkv", None, EncodeOptions(vad="energy"))
    assert report.warnings and all(str(with_track) in x and "track.srt" not in x for x in report.warnings)


def test_encode_refuses_subtitles_that_all_start_after_the_programme(tmp_path):
    src = _noise_programme(tmp_path / "prog.mp4")
    subs = tmp_path / "s.srt"
    subs.write_text("1\n10:00:00,500 --> 10:00:03,500\nBonjour à tous, il fait beau.\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"every cue starts after the end.*10:00:00"):
        pipeline.encode(src, tmp_path / "out.mp4", subs, EncodeOptions(vad="energy"))
    assert set(tmp_path.iterdir()) == {src, subs}


@pytest.mark.slow
def test_encode_reads_the_subtitles_in_the_encoding_given(tmp_path):
    src = _noise_programme(tmp_path / "prog.m4a", video=False)
    subs = tmp_path / "s.srt"
    subs.write_bytes("1\n00:00:00,500 --> 00:00:03,500\nÇa a été déjà.\n".encode("cp1252"))
    _, score = pipeline.encode(src, tmp_path / "out.m4a", subs, EncodeOptions(vad="energy", subtitle_encoding="cp1252"))
    assert score.cues[0].text == "Ça a été déjà."


@pytest.mark.parametrize("size", ["161x90", "160x96", None])
def test_the_video_carrier_refuses_an_odd_picture_or_none_and_says_to_mark_the_sound_alone(tmp_path, size):
    src = _noise_programme(tmp_path / ("prog.mkv" if size else "prog.m4a"), size=size or "", video=bool(size))
    subs = tmp_path / "s.srt"
    subs.write_text(SRT, encoding="utf-8")
    with pytest.raises(MediaError, match="--carriers audio"):
        pipeline.encode(src, tmp_path / ("out.mkv" if size else "out.m4a"), subs,
                        EncodeOptions(carriers=("audio", "video"), vad="energy"))
    assert set(tmp_path.iterdir()) == {src, subs}


@pytest.mark.slow
def test_a_picture_with_a_gap_is_marked_at_a_constant_rate_and_stays_in_sync(tmp_path):
    import av
    full = _noise_programme(tmp_path / "full.mkv", seconds=5, size="320x180")
    src = tmp_path / "vfr.mkv"          # a second of picture missing from 1 s (frames dropped upstream)
    _ffmpeg("-i", str(full), "-vf", r"select='not(between(n\,25\,49))'", "-fps_mode", "vfr", "-c:v", "libx264",
            "-preset", "ultrafast", "-c:a", "copy", str(src))
    subs = tmp_path / "s.srt"
    subs.write_text(SRT, encoding="utf-8")
    out = tmp_path / "out.mkv"
    from codec.mediawrite import VideoSettings
    pipeline.encode(src, out, subs, EncodeOptions(carriers=("audio", "video"), vad="energy",
                                                  video_settings=VideoSettings(preset="ultrafast")))

    def times(p):
        with av.open(str(p)) as c:
            s = c.streams.video[0]
            return sorted(int(pk.pts * s.time_base * 1000) for pk in c.demux(s) if pk.pts is not None)
    a, b = times(src), times(out)
    assert b[-1] == a[-1] and len(b) == 125                # the last frame where it was: picture and sound in sync
    assert max(y - x for x, y in zip(b, b[1:])) == 40      # and no frame of the picture sent ahead of its time


@pytest.mark.slow
def test_encode_warns_when_the_tracks_used_are_english_and_french_ones_are_there(tmp_path):
    base = _noise_programme(tmp_path / "base.mkv")
    srt = tmp_path / "s.srt"
    srt.write_text(SRT, encoding="utf-8")
    src = tmp_path / "two.mkv"
    _ffmpeg("-i", str(base), "-i", str(srt), "-i", str(srt), "-map", "0:v", "-map", "0:a", "-map", "0:a",
            "-map", "1", "-map", "2", "-c", "copy", "-c:s", "srt", "-metadata:s:a:0", "language=eng",
            "-metadata:s:a:1", "language=fra", "-metadata:s:s:0", "language=eng", "-metadata:s:s:1",
            "language=fre", str(src))
    report, _ = pipeline.encode(src, tmp_path / "out.mkv", None, EncodeOptions(vad="energy"))
    w = report.warnings
    assert any("audio track 0 is tagged 'eng'" in x and "--audio-track 1" in x for x in w), w
    assert any("subtitle track 0 is tagged 'eng'" in x and "--subtitle-track 1" in x for x in w), w
    report, _ = pipeline.encode(src, tmp_path / "out2.mkv", None,
                                EncodeOptions(vad="energy", audio_stream=1, subtitle_stream=1))
    assert not any("tagged" in x for x in report.warnings)


@pytest.mark.slow
def test_a_transport_stream_whose_clock_starts_an_hour_in_is_as_long_as_its_sound(tmp_path):
    base = _noise_programme(tmp_path / "base.ts", seconds=4)
    src = tmp_path / "off-air.ts"
    _ffmpeg("-i", str(base), "-c", "copy", "-output_ts_offset", "3600", str(src))
    subs = tmp_path / "s.srt"
    subs.write_text(SRT, encoding="utf-8")
    report, score = pipeline.encode(src, tmp_path / "out.ts", subs, EncodeOptions(vad="energy"))
    assert 3900 <= report.duration_ms <= 4200 and score.duration_ms <= 4200     # not one hour and 4 s
    assert report.to_json()["layers"]["audio"]["capacity_bps"] > 100


@pytest.mark.slow
def test_subtitle_times_count_from_the_file_s_start_when_the_sound_starts_late(tmp_path):
    base = _noise_programme(tmp_path / "base.mp4", seconds=6)
    src = tmp_path / "late-sound.mp4"             # two seconds of picture before the sound starts
    _ffmpeg("-i", str(base), "-itsoffset", "2", "-i", str(base), "-map", "0:v", "-map", "1:a", "-c", "copy", str(src))
    subs = tmp_path / "s.srt"
    subs.write_text("1\n00:00:03,000 --> 00:00:05,000\nBonjour à tous, il fait beau.\n", encoding="utf-8")
    report, score = pipeline.encode(src, tmp_path / "out.mp4", subs, EncodeOptions(vad="energy"))
    assert 1950 <= report.subtitle_offset_ms <= 2050
    # on the programme's clock (the sound's first sample) the cue is 2 s earlier than in the file
    assert score.cues[0].start_ms == 3000 - report.subtitle_offset_ms


@pytest.mark.slow
def test_a_flat_slate_keeps_its_video_carrier_whatever_its_own_bit_rate(tmp_path):
    # a dark-blue slate comes in at a few kbit/s: the marked picture mirrored that and lost every frame
    from codec.videomark import scan_file
    from codec.videomark.params import min_bit_rate
    src = tmp_path / "slate.mp4"
    _ffmpeg("-f", "lavfi", "-i", "color=c=0x101050:s=640x360:r=25:d=4", "-f", "lavfi", "-i",
            "anoisesrc=color=pink:amplitude=0.2:duration=4:sample_rate=48000", "-c:v", "libx264", "-preset",
            "ultrafast", "-pix_fmt", "yuv420p", "-ac", "2", "-c:a", "aac", "-b:a", "128k", "-shortest", str(src))
    subs = tmp_path / "s.srt"
    subs.write_text(SRT, encoding="utf-8")
    out = tmp_path / "out.mp4"
    from codec.mediawrite import VideoSettings
    report, _ = pipeline.encode(src, out, subs, EncodeOptions(carriers=("audio", "video"), vad="energy",
                                                              video_settings=VideoSettings(preset="ultrafast")))
    assert report.mux.to_json()["video_bit_rate"] == min_bit_rate(640, 360, 25)
    assert report.mux.to_json()["video_bit_rate_raised_from"] < 20_000
    found = [p for _i, p in scan_file(out, rng.DEFAULT_KEY) if p is not None]
    assert len(found) == 100


def test_carriers_by_name_band_is_the_top_line_band_with_the_audio():
    assert pipeline.parse_carriers("band") == ("audio", "video")
    assert pipeline.parse_carriers("audio,band") == pipeline.parse_carriers("audio,video") == ("audio", "video")
    assert pipeline.parse_carriers("audio") == ("audio",)
    with pytest.raises(InputError, match="--carriers"):
        pipeline.parse_carriers("audio,radio")


def test_a_stream_the_encoder_cannot_build_is_refused_naming_the_file_and_the_cue():
    from codec.errors import StreamError
    from codec.score import CueInfo, Score
    sc = Score(cues=[CueInfo(1, 0, 1000, "Bonjour.", "audio", ""), CueInfo(7, 1200, 3400, "Au revoir.", "audio", "")])
    e = pipeline._named(StreamError("the key window at 1500 ms: a key too long", at_ms=1500), sc, "s.srt")
    assert str(e).startswith("s.srt: cue 7 (00:00:01,200 --> 00:00:03,400, \"Au revoir.\"): the key window at 1500")
    e = pipeline._named(StreamError("no time"), sc, "s.srt")
    assert str(e) == "s.srt: no time"
