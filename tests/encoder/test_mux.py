"""encoder.mux: marked streams re-encoded like the input, everything else copied untouched."""

import subprocess
from fractions import Fraction

import av
import numpy as np
import pytest

from codec.errors import MediaError
from codec.media import ffmpeg_exe
from codec.probe import probe
from codec.mediaread import read_audio, video_frames
from cuecast.material.programmes import sync_offsets, sync_programme
from codec.mediawrite import AudioSettings
from encoder.mux import extract_subtitles, write_programme

pytestmark = pytest.mark.slow


def packets(path):
    """Every packet of every stream: (pts, dts, duration, keyframe, bytes)."""
    out = {}
    with av.open(str(path)) as c:
        for p in c.demux():
            if p.size == 0 and p.pts is None:
                continue
            out.setdefault(p.stream_index, []).append((p.pts, p.dts, p.duration, p.is_keyframe, bytes(p)))
    return out


def marked(x, seed=0):
    """A stand-in for a marker's output: the programme's sound with a tone sweep added."""
    t = np.arange(len(x)) / 48000
    sweep = 0.2 * np.sin(2 * np.pi * (500 * t + 150 * t ** 2))
    return (x * 0.8 + sweep[:, None]).astype(np.float32)


@pytest.fixture(scope="module", params=["mp4", "mkv", "ts"])
def programme(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(f"mux-{request.param}")
    src = d / f"prog.{request.param}"
    sync_programme(src, duration_ms=5000)
    out = d / f"marked.{request.param}"
    a = read_audio(src)
    report = write_programme(src, out, audio=marked(a.samples))
    return src, out, a, report


def test_every_stream_but_the_marked_audio_is_copied_bit_identical(programme):
    src, out, _, report = programme
    a, b = packets(src), packets(out)
    copied = [s for s in report.streams if s["action"] == "copied"]
    assert {s["kind"] for s in copied} >= {"video", "audio"}
    for s in copied:
        assert b[s["output_index"]] == a[s["input_index"]], s


def test_the_marked_audio_keeps_codec_bitrate_rate_and_layout(programme):
    src, out, _, _ = programme
    i, o = probe(src, scan=True), probe(out, scan=True)
    assert len(i.streams) == len(o.streams)
    for s, t in zip(i.streams, o.streams):
        assert (s.kind, s.codec, s.language, s.disposition) == (t.kind, t.codec, t.language, t.disposition)
        if s.kind == "audio":
            assert (s.sample_rate, s.channels, s.layout) == (t.sample_rate, t.channels, t.layout)
            assert abs(t.bit_rate - s.bit_rate) <= 0.1 * s.bit_rate
        if s.kind == "video":
            assert (s.frame_rate, s.width, s.height, s.pix_fmt) == (t.frame_rate, t.width, t.height, t.pix_fmt)
    assert abs(o.duration_ms - i.duration_ms) <= 40           # one frame at 25 fps
    assert [(c.start_ms, c.end_ms, c.title) for c in o.chapters] == [(c.start_ms, c.end_ms, c.title) for c in i.chapters]
    assert o.metadata.get("title") == i.metadata.get("title")


def test_the_marked_audio_is_the_samples_given_in_their_place(programme):
    src, out, a, _ = programme
    got = read_audio(out).samples
    want = marked(a.samples)
    # where the output's first sample sits against the input's, in programme time
    # (an MP2 encoder starts its stream earlier by its priming; an AAC in MP4 says so in its edit list)
    expected = int(round((probe(src).audio[0].start_exact - probe(out).audio[0].start_exact) * 48000))
    n = min(len(got), len(want)) - 2000
    g, w = got[:n, 0].astype(np.float64), want[:n, 0].astype(np.float64)
    from scipy.signal import correlate
    full = correlate(g, w, mode="full", method="fft")          # full[n - 1 + k] = sum g[i + k] w[i]
    window = full[n - 1 - 1000:n + 1000]
    best = int(np.argmax(window)) - 1000
    assert abs(best - expected) <= 8, (best, expected)          # within 0.17 ms
    g = g[max(0, best):n + min(0, best)]
    w = w[max(0, -best):n - max(0, best)]
    snr = 10 * np.log10(np.sum(w ** 2) / np.sum((g - w) ** 2))
    assert snr > 15, snr


def test_audio_video_sync_is_unchanged(programme):
    src, out, _, _ = programme
    before, after = sync_offsets(src), sync_offsets(out)
    assert np.max(np.abs(after - before)) < 2.0, (before, after)


@pytest.mark.parametrize("ext", ["mp4", "ts"])
def test_replacing_the_video_keeps_sync_and_copies_the_audio(tmp_path, ext):
    src = tmp_path / f"prog.{ext}"
    sync_programme(src, duration_ms=4000, subtitles_track=False)

    def frames():
        for f in video_frames(src, pix_fmt="yuv420p"):
            f = f.copy()
            f[:2] = 235                                   # a mark in the top lines of the luma
            yield f

    out = tmp_path / f"marked.{ext}"
    report = write_programme(src, out, video=frames())
    assert report.video_frames == 100
    i, o = probe(src), probe(out)
    v = o.video_stream(0)
    assert (v.codec, v.frame_rate, v.width, v.height) == ("h264", i.video[0].frame_rate, 320, 240)
    a, b = packets(src), packets(out)
    assert b[1] == a[1] and b[2] == a[2]
    assert np.max(np.abs(sync_offsets(out) - sync_offsets(src))) < 2.0
    top = next(video_frames(out, pix_fmt="gray"))[:2]
    assert np.mean(top) > 200


@pytest.mark.parametrize("interruption", [RuntimeError, KeyboardInterrupt])
def test_an_interrupted_write_leaves_nothing_under_the_final_name(tmp_path, interruption):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=2000, subtitles_track=False, chapters=False)
    a = read_audio(src)
    out = tmp_path / "marked.mp4"

    def blocks():
        yield a.samples[:20000]
        yield a.samples[20000:40000]
        raise interruption("the marker failed half-way")

    with pytest.raises(interruption, match="half-way"):
        write_programme(src, out, audio=blocks())
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prog.mp4"]


def test_a_failed_write_leaves_an_existing_output_as_it_was(tmp_path):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=1000, second_audio=False, subtitles_track=False, chapters=False)
    out = tmp_path / "marked.mp4"
    out.write_bytes(b"previous run")
    a = read_audio(src)
    with pytest.raises(MediaError, match="marked.mp4"):
        write_programme(src, out, audio=a.samples, audio_settings=AudioSettings(bit_rate=128000,
                                                                                options=("-no_such_option", "1")))
    assert out.read_bytes() == b"previous run"
    assert len(list(tmp_path.iterdir())) == 2


def test_the_input_is_never_the_output(tmp_path):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=1000, second_audio=False, subtitles_track=False, chapters=False)
    before = src.read_bytes()
    with pytest.raises(MediaError, match="never modifies its input"):
        write_programme(src, tmp_path / "." / "prog.mp4", audio=read_audio(src).samples)
    assert src.read_bytes() == before


def test_the_users_settings_override_the_inputs(tmp_path):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=2000, second_audio=False, subtitles_track=False, chapters=False)
    out = tmp_path / "marked.mkv"
    write_programme(src, out, audio=read_audio(src).samples,
                    audio_settings=AudioSettings(codec="ac3", bit_rate=192000, sample_rate=44100))
    a = probe(out).audio_stream(0)
    assert (a.codec, a.bit_rate, a.sample_rate, a.channels) == ("ac3", 192000, 44100, 2)


def test_a_subtitle_track_inside_a_programme_is_extracted_to_srt(tmp_path):
    src = tmp_path / "prog.mp4"
    events = sync_programme(src, duration_ms=3000, second_audio=False, chapters=False)
    srt = extract_subtitles(src, tmp_path / "subs.srt")
    import pysrt
    subs = pysrt.open(str(srt))
    assert [s.text for s in subs] == [f"Top {i + 1}" for i in range(len(events))]
    assert [s.start.ordinal for s in subs] == events
    with pytest.raises(MediaError, match="no subtitle track"):
        mute = tmp_path / "nosubs.mp4"
        sync_programme(mute, duration_ms=1000, second_audio=False, subtitles_track=False, chapters=False)
        extract_subtitles(mute, tmp_path / "x.srt")


def test_both_carriers_at_once_stream_through_without_deadlock(tmp_path):
    src = tmp_path / "prog.ts"
    sync_programme(src, duration_ms=4000, subtitles_track=False)
    from codec.mediaread import audio_blocks

    def frames():
        for f in video_frames(src, pix_fmt="yuv420p"):
            f = f.copy()
            f[:2] = 16
            yield f

    out = tmp_path / "marked.ts"
    report = write_programme(src, out, audio=(b * 0.9 for b in audio_blocks(src, 4800)), video=frames(),
                             timeout=120)
    assert report.video_frames == 100 and report.audio_samples >= 4000 * 48
    actions = [s["action"] for s in report.streams]
    assert actions == ["re-encoded (marked video)", "re-encoded (marked audio)", "copied"]
    assert packets(out)[2] == packets(src)[2]
    assert np.max(np.abs(sync_offsets(out) - sync_offsets(src))) < 2.0


@pytest.mark.parametrize("ext, codec, bitrate", [("mov", "pcm_s16le", None), ("mkv", "ac3", "192k"),
                                                 ("mkv", "eac3", "224k"), ("mkv", "libmp3lame", "128k")])
def test_other_broadcast_codecs_are_written_back_as_they_came(tmp_path, ext, codec, bitrate):
    src = tmp_path / f"prog.{ext}"
    sync_programme(src, duration_ms=4000, audio_codec=codec, audio_bitrate=bitrate, subtitles_track=False)
    out = tmp_path / f"marked.{ext}"
    write_programme(src, out, audio=read_audio(src).samples * 0.5)
    i, o = probe(src, scan=True).audio[0], probe(out, scan=True).audio[0]
    assert (o.codec, o.sample_rate, o.channels, o.layout) == (i.codec, i.sample_rate, i.channels, i.layout)
    if bitrate:
        assert abs(o.bit_rate - i.bit_rate) <= 0.05 * i.bit_rate
    assert packets(out)[0] == packets(src)[0]
    assert np.max(np.abs(sync_offsets(out) - sync_offsets(src))) < 2.0


@pytest.mark.parametrize("codec", ["mpeg2video", "mpeg4"])
def test_an_mpeg2_or_mpeg4_picture_in_mpeg_ts_is_re_encoded_as_it_came_and_in_sync(tmp_path, codec):
    # MPEG-TS runs on a 90 kHz clock that the MPEG-1/2 encoder refuses outright (and MPEG-4 part 2
    # beyond 65535): DVB's own format must still be written back
    h264 = tmp_path / "prog.ts"
    sync_programme(h264, duration_ms=4000, subtitles_track=False, second_audio=False)
    src = tmp_path / f"prog-{codec}.ts"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-copyts", "-i", str(h264),
                    "-map", "0", "-c:v", codec, "-q:v", "3", "-c:a", "copy", "-muxdelay", "0", "-muxpreload", "0",
                    str(src)], check=True)
    out = tmp_path / "marked.ts"
    report = write_programme(src, out, video=(f for f in video_frames(src, pix_fmt="yuv420p")), timeout=120)
    assert report.video_frames == 100
    assert probe(out).video_stream(0).codec == codec
    assert packets(out)[1] == packets(src)[1]
    # the encoder's clock is then the frame's: a start moves by half a frame (20 ms) at most
    assert np.max(np.abs(sync_offsets(out) - sync_offsets(src))) <= 20.0


def test_an_8_bit_wav_is_written_back_as_8_bit(tmp_path):
    src = tmp_path / "prog.wav"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "sine=frequency=440:duration=2:sample_rate=48000", "-c:a", "pcm_u8", str(src)], check=True)
    out = tmp_path / "marked.wav"
    write_programme(src, out, audio=read_audio(src).samples * 0.5)
    i, o = probe(src).audio[0], probe(out).audio[0]
    assert (o.codec, o.sample_rate, o.channels) == ("pcm_u8", 48000, 1) == (i.codec, i.sample_rate, i.channels)


def test_an_mkv_s_srt_track_is_converted_for_an_mp4_and_copied_into_an_mkv(tmp_path):
    src = tmp_path / "prog.mkv"
    sync_programme(src, duration_ms=2000, second_audio=False, chapters=False)
    a = read_audio(src).samples
    mp4 = write_programme(src, tmp_path / "marked.mp4", audio=a)
    assert [s["action"] for s in mp4.streams if s["kind"] == "subtitle"] == [
        "converted to mov_text (a mp4 file holds no subrip subtitles)"]
    text = extract_subtitles(src, tmp_path / "a.srt").read_text(encoding="utf-8").strip()
    assert extract_subtitles(tmp_path / "marked.mp4", tmp_path / "b.srt").read_text(encoding="utf-8").strip() == text
    mkv = write_programme(src, tmp_path / "marked.mkv", audio=a)
    assert [s["action"] for s in mkv.streams if s["kind"] == "subtitle"] == ["copied"]


def test_a_programme_written_to_a_container_that_cannot_hold_its_picture_says_so(tmp_path):
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=1000, second_audio=False, subtitles_track=False, chapters=False)
    with pytest.raises(MediaError, match=r"wav muxer does not support any stream of type video.*same extension"):
        write_programme(src, tmp_path / "marked.wav", audio=read_audio(src).samples)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prog.mp4"]


@pytest.mark.parametrize("codec, ext", [("libx264", "mp4"), ("mpeg2video", "ts")])
def test_an_interlaced_anamorphic_picture_keeps_its_field_order_its_shape_and_its_colour_tags(tmp_path, codec, ext):
    src = tmp_path / f"sd.{ext}"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "testsrc=size=720x576:rate=25:duration=1", "-f", "lavfi", "-i",
                    "anoisesrc=duration=1:sample_rate=48000", "-vf",
                    "setsar=64/45,setfield=tff,setparams=color_primaries=bt470bg:color_trc=bt470bg:colorspace=bt470bg",
                    "-flags", "+ildct+ilme", "-field_order", "tt", "-c:v", codec, "-c:a", "aac" if ext == "mp4" else "mp2",
                    str(src)], check=True)
    i = probe(src).video_stream(0)
    assert i.sar == Fraction(64, 45) and i.field_order in ("tt", "tb")
    assert dict(i.color)["colorspace"] == "bt470bg" and dict(i.color)["color_primaries"] == "bt470bg"
    out = tmp_path / f"marked.{ext}"
    write_programme(src, out, video=(f for f in video_frames(src, pix_fmt="yuv420p")), timeout=120)
    o = probe(out).video_stream(0)
    assert (o.codec, o.sar, o.field_order) == (i.codec, i.sar, i.field_order)     # 16:9 stays 16:9, 576i stays 576i
    assert o.color == i.color                                                     # and its colours are its own


def test_a_flat_slate_s_marked_picture_is_not_starved_by_the_input_s_own_bit_rate(tmp_path, colour="0x101050"):
    # a flat slate comes in at a few kbit/s; an encode mirroring that rate lost the whole band
    from codec.videomark import VideoModem
    from codec.videomark.params import min_bit_rate
    src = tmp_path / "slate.mp4"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    f"color=c={colour}:s=640x360:r=25:d=2", "-f", "lavfi", "-i",
                    "sine=frequency=440:sample_rate=48000:duration=2", "-c:v", "libx264", "-preset", "ultrafast",
                    "-pix_fmt", "yuv420p", "-c:a", "aac", "-shortest", str(src)], check=True)
    assert probe(src).video[0].bit_rate < 20_000
    m = VideoModem(640, 360, 25, 1, b"k")

    def frames():
        for i, f in enumerate(video_frames(src, pix_fmt="yuv420p")):
            g = f.copy()
            g[:360] = m.embed_frame(f[:360], bytes([i]) * 32, counter=i)
            yield g
    out = tmp_path / "marked.mp4"
    floor = min_bit_rate(640, 360, 25)
    rep = write_programme(src, out, video=frames(), video_min_bit_rate=floor)
    assert rep.video_bit_rate == floor and rep.video_bit_rate_raised_from < 20_000
    got = [m.detect_frame(f[:360]) for f in video_frames(out, pix_fmt="yuv420p")]
    assert [p.counter if p else None for p in got] == list(range(50))


# --- subtitles carried as broadcasts carry them ----------------------------------------------------

def _broadcast_cues():
    from cuecast.material.subfiles import SubCue
    return [SubCue(1000, 2500, (("white", "Bonjour à tous."),)),
            SubCue(3000, 4500, (("yellow", "Où êtes-vous ?"), ("cyan", "Je suis là."))),
            SubCue(5000, 6500, (("cyan", "Il fera très beau."),))]


@pytest.fixture(scope="module")
def teletext_programme(tmp_path_factory):
    from cuecast.material.broadcast import teletext_ts, with_stream
    d = tmp_path_factory.mktemp("teletext")
    src = d / "prog.ts"
    sync_programme(src, duration_ms=7000)
    start = min(s.start_ms for s in probe(src).streams)
    teletext_ts(_broadcast_cues(), d / "ttx.ts", start_ms=start, end_ms=7000)
    return with_stream(src, d / "ttx.ts", d / "prog-teletext.ts")


def test_a_dvb_teletext_track_is_read_from_its_page_with_its_speaker_colours(teletext_programme, tmp_path):
    from encoder.subtitles import read_subtitles
    info = probe(teletext_programme)
    assert info.subtitles[0].codec == "dvb_teletext" and info.subtitles[0].text
    cues, warnings = read_subtitles(str(extract_subtitles(teletext_programme, tmp_path / "t.srt", 0, info, 888)))
    assert [(c.start_ms, c.end_ms) for c in cues] == [(1000, 2500), (3000, 4500), (5000, 6500)] and not warnings
    assert cues[1].text == "- Où êtes-vous ?\n- Je suis là." and cues[1].speakers == ("colour:yellow", "colour:cyan")


def test_a_teletext_page_that_holds_nothing_is_named_with_the_option_to_give(teletext_programme, tmp_path):
    with pytest.raises(MediaError, match=r"nothing on page 777.*--teletext-page"):
        extract_subtitles(teletext_programme, tmp_path / "t.srt", 0, teletext_page=777)
    assert not list(tmp_path.iterdir())


def test_cea608_captions_in_the_picture_are_read(tmp_path):
    from cuecast.material.broadcast import with_cea608
    from encoder.mux import extract_captions
    from encoder.subtitles import read_subtitles
    src = tmp_path / "prog.mp4"
    sync_programme(src, duration_ms=7000)
    cc = with_cea608(src, _broadcast_cues(), tmp_path / "cc.mp4")
    cues, _ = read_subtitles(str(extract_captions(cc, tmp_path / "cc.ass")))
    assert [c.text for c in cues] == ["Bonjour à tous.", "- Où êtes-vous ?\n- Je suis là.", "Il fera très beau."]
    # a caption shows from its End Of Caption (a frame's precision); ffmpeg's cc_dec ends it at the next one
    assert all(abs(c.start_ms - t.start_ms) <= 40 for c, t in zip(cues, _broadcast_cues()))
    assert extract_captions(src, tmp_path / "none.ass") is None


def test_bitmap_subtitles_are_named_and_refused_with_advice(tmp_path):
    from cuecast.material.broadcast import dvb_bitmap_ts
    out = dvb_bitmap_ts(tmp_path / "dvbsub.ts")
    assert probe(out).subtitles[0].codec == "dvb_subtitle"
    with pytest.raises(MediaError, match=r"dvb_subtitle, pictures rather than text.*no OCR.*--subs"):
        extract_subtitles(out, tmp_path / "x.srt")


@pytest.mark.parametrize("ext, layout, codec, video", [
    ("ts", "5.1(side)", ["-c:a", "eac3", "-b:a", "384k"], ["-c:v", "libx264"]),      # a DVB programme's E-AC-3
    ("mov", "5.1", ["-c:a", "pcm_s24le"], ["-c:v", "libx264"]),                       # a PCM master in MOV
    ("mxf", "stereo", ["-c:a", "pcm_s24le"], ["-c:v", "mpeg2video", "-b:v", "4M"]),   # and in MXF
    ("mkv", "7.1", ["-c:a", "aac", "-b:a", "512k"], ["-c:v", "libx264"]),
])
def test_a_multichannel_or_pcm_master_is_written_back_as_it_came(tmp_path, ext, layout, codec, video):
    src = tmp_path / f"master.{ext}"
    n = {"stereo": 2, "5.1": 6, "5.1(side)": 6, "7.1": 8}[layout]
    expr = "|".join(f"0.2*sin({300 + 50 * k}*2*PI*t)" for k in range(n))
    subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-f", "lavfi", "-i",
                    "testsrc2=size=320x180:rate=25:duration=3", "-f", "lavfi", "-i",
                    f"aevalsrc={expr}:c={layout}:s=48000:d=3", *video, *codec, str(src)], check=True)
    i = probe(src, scan=True).audio[0]
    assert i.channels == n and len(i.channel_names) == n
    out = tmp_path / f"marked.{ext}"
    write_programme(src, out, audio=read_audio(src).samples * 0.5)
    o = probe(out, scan=True).audio[0]
    assert (o.codec, o.sample_rate, o.channels, o.layout) == (i.codec, i.sample_rate, i.channels, i.layout)
    assert packets(out)[0] == packets(src)[0]


def test_the_columns_of_a_mark_replace_one_mono_track_each_and_the_others_are_copied(tmp_path):
    src = tmp_path / "master.mov"
    expr = "0.2*sin(300*2*PI*t)"
    cmd = [ffmpeg_exe(), "-v", "error", "-y", "-f", "lavfi", "-i", "testsrc2=size=320x180:rate=25:duration=3"]
    maps = []
    for k, lab in enumerate(["FL", "FR", "FC", "LFE"]):
        cmd += ["-f", "lavfi", "-i", f"aevalsrc={expr}:c={lab}:s=48000:d=3"]
        maps += ["-map", f"{k + 1}:a"]
    subprocess.run(cmd + ["-map", "0:v", *maps, "-c:v", "libx264", "-c:a", "pcm_s24le", str(src)], check=True)
    x = np.concatenate([read_audio(src, t).samples for t in (0, 1, 2)], axis=1)
    marks = x * np.array([0.25, 0.5, 0.75], np.float32)
    out = tmp_path / "marked.mov"
    rep = write_programme(src, out, audio=marks, audio_split=(0, 1, 2))
    assert [s["action"].split(" (")[0] for s in rep.streams] == ["copied", "re-encoded", "re-encoded", "re-encoded",
                                                                  "copied"]
    for t, g in zip((0, 1, 2), (0.25, 0.5, 0.75)):
        y, ref = read_audio(out, t).samples[:, 0], read_audio(src, t).samples[:, 0] * g
        assert np.max(np.abs(y[:len(ref)] - ref[:len(y)])) < 1e-4
    assert packets(out)[4] == packets(src)[4]                  # the LFE track untouched
    assert [s.channel_names for s in probe(out).audio] == [("FL",), ("FR",), ("FC",), ("LFE",)]
