"""codec.probe: describing media, refusing broken media clearly, decoding through pipes."""

from fractions import Fraction

import numpy as np
import pytest

from codec.errors import CuecastError, MediaError
from codec.probe import probe
from codec.mediaread import audio_blocks, read_audio, video_frames
from cuecast.material.programmes import click_times, flash_times, sync_programme


@pytest.fixture(scope="module")
def programme(tmp_path_factory):
    p = tmp_path_factory.mktemp("probe") / "prog.mp4"
    events = sync_programme(p, duration_ms=4000)
    return p, events


@pytest.mark.slow
def test_probe_describes_streams_chapters_and_metadata(programme):
    path, _ = programme
    info = probe(path)
    assert info.is_mp4 and info.duration_ms == 4000
    v = info.video_stream(0)
    assert (v.codec, v.width, v.height, v.pix_fmt, v.frame_rate) == ("h264", 320, 240, "yuv420p", Fraction(25))
    a0, a1 = info.audio
    assert (a0.codec, a0.sample_rate, a0.channels, a0.layout, a0.language) == ("aac", 48000, 2, "stereo", "fra")
    assert (a1.channels, a1.layout, a1.language) == (1, "mono", "eng")
    assert 100_000 < a0.bit_rate < 160_000
    assert "default" in a0.disposition and "default" not in a1.disposition
    s = info.subtitle_stream(0)
    assert s.codec == "mov_text" and s.text is True and s.language == "fra"
    assert [c.title for c in info.chapters] == ["Début", "Milieu"]
    assert info.chapters[1].start_ms == 2000
    assert info.metadata["title"] == "Essai de synchronisation"
    assert info.to_json()["streams"][0]["frame_rate"] == "25/1"


def test_scan_counts_packets_and_finds_the_stream_ends(programme):
    path, _ = programme
    info = probe(path, scan=True)
    v = info.video_stream(0)
    assert v.packets == 100 and v.end_ms == 4000
    assert info.audio[0].packets >= 4000 * 48 // 1024


def test_a_truncated_mp4_with_its_index_first_is_reported_as_truncated(programme, tmp_path):
    path, _ = programme
    cut = tmp_path / "cut.mp4"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(MediaError, match=r"cut\.mp4.*truncated.*again"):
        probe(cut, scan=True)


@pytest.mark.slow
def test_an_mp4_cut_before_its_index_is_reported_with_the_file_name(tmp_path):
    p = tmp_path / "noindex.mp4"
    sync_programme(p.with_suffix(".mkv"), duration_ms=2000, subtitles_track=False, chapters=False)
    # an MP4 written without +faststart keeps its index (moov) at the end: cut it off
    from codec.media import run_ffmpeg
    full = tmp_path / "full.mp4"
    run_ffmpeg(["-i", str(p.with_suffix(".mkv")), "-map", "0", "-c", "copy", str(full)], "remux")
    data = full.read_bytes()
    assert data.find(b"moov") > data.find(b"mdat")
    p.write_bytes(data[: int(len(data) * 0.8)])
    with pytest.raises(MediaError, match=r"noindex\.mp4.*(truncated|moov)"):
        probe(p)


def test_a_text_file_named_mp4_is_called_a_text_file(tmp_path):
    p = tmp_path / "notes.mp4"
    p.write_text("1\n00:00:01,000 --> 00:00:02,000\nBonjour\n", encoding="utf-8")
    with pytest.raises(MediaError, match=r"notes\.mp4.*text file"):
        probe(p)


@pytest.mark.parametrize("make, words", [
    (lambda p: None, "no such file"),
    (lambda p: p.write_bytes(b""), "empty"),
    (lambda p: p.mkdir(), "directory"),
    (lambda p: p.write_bytes(bytes(range(256)) * 64), "not a media file"),
])
def test_unreadable_inputs_raise_media_errors_naming_the_file(tmp_path, make, words):
    p = tmp_path / "prog.mp4"
    make(p)
    with pytest.raises(MediaError, match=words) as e:
        probe(p)
    assert str(p) in str(e.value)
    assert isinstance(e.value, CuecastError)


def test_a_programme_without_audio_says_so(tmp_path):
    p = tmp_path / "mute.mp4"
    from codec.media import run_ffmpeg
    run_ffmpeg(["-f", "lavfi", "-i", "testsrc2=s=160x120:r=25:d=1", "-c:v", "libx264", str(p)], "mute")
    info = probe(p)
    with pytest.raises(MediaError, match=r"mute\.mp4.*no audio track"):
        info.audio_stream(0)
    with pytest.raises(MediaError, match=r"mute\.mp4.*no audio track"):
        read_audio(p)


def test_read_audio_gives_float32_at_the_streams_own_rate_with_clicks_in_place(programme):
    path, events = programme
    a = read_audio(path)
    assert a.samples.dtype == np.float32 and a.samples.shape == (4000 * 48, 2) and a.sample_rate == 48000
    clicks = click_times(a.samples, a.sample_rate)
    assert len(clicks) == len(events)
    assert np.max(np.abs(np.array(clicks) - np.array(events))) < 1.0
    mono = read_audio(path, 1)
    assert mono.samples.shape[1] == 1


def test_audio_blocks_join_into_read_audio(programme):
    path, _ = programme
    blocks = list(audio_blocks(path, 10000))
    assert all(len(b) == 10000 for b in blocks[:-1])
    assert np.array_equal(np.concatenate(blocks), read_audio(path).samples)
    part = read_audio(path, start_ms=1000, duration_ms=500)
    assert len(part.samples) == 24000


def test_video_frames_come_in_every_layout_with_the_flashes_in_place(programme):
    path, events = programme
    grey = list(video_frames(path, pix_fmt="gray"))
    assert len(grey) == 100 and grey[0].shape == (240, 320)
    assert flash_times(iter(grey)) == events
    f = next(video_frames(path, pix_fmt="yuv420p"))
    assert f.shape == (360, 320)
    f = next(video_frames(path, pix_fmt="rgba", size=(160, 120)))
    assert f.shape == (120, 160, 4)


def test_a_stream_is_named_by_its_codec_not_by_the_decoder_ffmpeg_picks(tmp_path):
    import subprocess
    from codec.media import ffmpeg_exe
    p = tmp_path / "song.mkv"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "sine=frequency=440:duration=1:sample_rate=44100", "-c:a", "libmp3lame", str(p)], check=True)
    assert probe(p).audio_stream(0).codec == "mp3"          # ffmpeg decodes it with "mp3float"


def test_video_frames_at_a_constant_rate_fill_a_gap_in_a_variable_rate_picture(tmp_path):
    import subprocess
    from codec.media import ffmpeg_exe
    p = tmp_path / "vfr.mkv"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "testsrc=size=64x48:rate=25:duration=4", "-vf", r"select='not(between(n\,25\,49))'",
                    "-fps_mode", "vfr", "-c:v", "libx264", "-preset", "ultrafast", str(p)], check=True)
    assert len(list(video_frames(p, pix_fmt="gray"))) == 75             # a second of picture missing
    frames = list(video_frames(p, pix_fmt="gray", constant_rate=True))
    assert len(frames) == 100                                            # one frame every 40 ms again
    assert np.array_equal(frames[30], frames[24])                        # the gap holds the frame before it


def test_atomic_output_onto_a_folder_is_refused_and_leaves_nothing(tmp_path):
    from codec.mediawrite import atomic_output
    (tmp_path / "out.mp4").mkdir()
    with pytest.raises(MediaError, match="is a folder"):
        with atomic_output(tmp_path / "out.mp4") as part:
            part.write_bytes(b"x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mp4"]


def test_damaged_packets_ffmpeg_goes_past_are_logged_once_not_silent(tmp_path, caplog):
    import random
    import subprocess
    from codec.media import ffmpeg_exe
    p = tmp_path / "prog.ts"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "sine=frequency=440:duration=4:sample_rate=48000", "-c:a", "aac", str(p)], check=True)
    b = bytearray(p.read_bytes())
    r = random.Random(3)
    for _ in range(20):                                 # transport packets hit by bit errors
        i = r.randrange(len(b) // 4, 3 * len(b) // 4)
        b[i:i + 188] = bytes(r.randrange(256) for _ in range(188))
    p.write_bytes(bytes(b))
    with caplog.at_level("WARNING", logger="codec.mediaread"):
        n = sum(len(x) for x in audio_blocks(p))
        n2 = sum(len(x) for x in audio_blocks(p))
    assert n > 3 * 48000 and n2 == n                     # the sound is still read whole
    hits = [rec for rec in caplog.records if "damaged packets" in rec.getMessage()]
    assert len(hits) == 1 and "prog.ts" in hits[0].getMessage()


def test_ffmpeg_failures_are_quoted_by_their_cause_with_what_to_do():
    from pathlib import Path
    from codec.mediawrite import ffmpeg_failure
    err = ("[aac_adtstoasc @ 0x1] Error parsing ADTS frame header!\n"
           "[mp4 @ 0x2] Error applying bitstream filters to an output packet for stream #1: Invalid data\n"
           "[aost#0:1/copy @ 0x3] Task finished with error code: -1094995529 (Invalid data)\n"
           "[out#0/mp4 @ 0x4] Nothing was written into output file, because at least one of its streams received "
           "no packets.\n")
    said = ffmpeg_failure(err, Path("cued.mp4"), 1)
    assert said.startswith("[aac_adtstoasc @ 0x1] Error parsing ADTS frame header!")
    assert "Task finished" not in said and "Nothing was written" not in said
    assert "damaged" in said and "input's own container" in said
    assert ffmpeg_failure("", Path("x.mp4"), 7) == "exit status 7"


def test_a_truncated_file_can_be_described_as_far_as_it_goes_for_a_reader_that_asks(programme, tmp_path):
    path, _ = programme
    cut = tmp_path / "cut.mp4"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    info = probe(cut, scan=True, truncated_ok=True)
    assert info.truncated and "cut.mp4" in info.truncated and "truncated" in info.truncated
    v = info.video_stream(0)
    assert 0 < v.end_ms - v.start_ms < 3500 and info.duration_ms == 4000     # the data stops before the index says
    assert probe(path, scan=True, truncated_ok=True).truncated is None


def test_a_cover_picture_is_not_taken_for_a_picture_cut_short(tmp_path):
    import subprocess
    from codec.media import ffmpeg_exe
    run = lambda *a: subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *a], check=True)
    run("-f", "lavfi", "-i", "testsrc=size=64x64:duration=0.04", "-frames:v", "1", str(tmp_path / "c.png"))
    run("-f", "lavfi", "-i", "sine=duration=4:sample_rate=48000", "-i", str(tmp_path / "c.png"), "-map", "0",
        "-map", "1", "-c:a", "aac", "-c:v", "copy", "-disposition:v", "attached_pic", str(tmp_path / "song.m4a"))
    info = probe(tmp_path / "song.m4a", scan=True)                # was: "is truncated: its video track..."
    assert "attached_pic" in info.video[0].disposition and info.audio_stream(0).codec == "aac"


# --- the track the cues are carried in --------------------------------------------------------------

def _multi_mono(path, ext, labels, titles):
    """A master with one mono PCM track per channel (labelled as MOV keeps it, titled as MKV keeps it)."""
    import subprocess
    import numpy as np
    from codec.media import ffmpeg_exe
    raw = path.parent / "z.f32"
    np.zeros(48000, "<f4").tofile(raw)
    cmd = [ffmpeg_exe(), "-v", "error", "-y", "-f", "lavfi", "-i", "testsrc2=size=320x180:rate=25:duration=1"]
    maps = []
    for k, (lab, title) in enumerate(zip(labels, titles)):
        cmd += ["-f", "f32le", "-ar", "48000", "-ch_layout", lab, "-i", str(raw)]
        maps += ["-map", f"{k + 1}:a"] + ([f"-metadata:s:a:{k}", f"title={title}"] if title else [])
    video = ["-c:v", "mpeg2video"] if ext == "mxf" else ["-c:v", "libx264"]
    subprocess.run(cmd + ["-map", "0:v", *maps, *video, "-c:a", "pcm_s24le", str(path)], check=True)
    return path


@pytest.mark.parametrize("ext, titles, centre, how", [
    ("mov", [None] * 6, 2, "labelled FC"),                         # MOV keeps each track's channel label
    ("mkv", ["Left", "Right", "Centre", "LFE", "Ls", "Rs"], 2, "titled 'Centre'"),
    ("mxf", [None] * 6, 2, "unlabelled"),                          # MXF as ffmpeg reads it: the usual order
])
def test_the_centre_track_of_a_master_with_one_mono_track_per_channel_is_chosen(tmp_path, ext, titles, centre, how):
    from codec.probe import cued_audio_track, mono_roles
    p = _multi_mono(tmp_path / f"master.{ext}", ext, ["FL", "FR", "FC", "LFE", "BL", "BR"], titles)
    k, why = cued_audio_track(probe(p))
    assert k == centre and how in why
    assert mono_roles(probe(p).audio) == {"FL": 0, "FR": 1, "FC": 2}      # the tracks the mark goes into


@pytest.mark.slow
def test_the_audio_track_in_the_subtitles_language_is_chosen(tmp_path):
    from codec.probe import cued_audio_track, same_language
    from cuecast.material.programmes import sync_programme
    p = tmp_path / "two.mkv"
    sync_programme(p, duration_ms=3000)                                   # track 0 French, track 1 English
    langs = [s.language for s in probe(p).audio]
    assert cued_audio_track(probe(p))[0] == langs.index("fra")
    assert cued_audio_track(probe(p), "en-GB")[0] == langs.index("eng")
    assert "the subtitles' language (en-GB)" in cued_audio_track(probe(p), "en-GB")[1]
    assert same_language("fre", "fr-CA") and not same_language("fr", "en")
