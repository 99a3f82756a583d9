"""Subtitle reading: every defect of issue 2 with a named fixture file made in tmp_path."""

import os

import pytest

from codec.errors import InputError, SubtitleError
from encoder.subtitles import MAX_BYTES, fmt_ms, read_subtitles

TEXT = """1
00:00:01,000 --> 00:00:02,500
Voilà l'été, déjà !

2
00:00:02,600 --> 00:00:04,000
Où est le garçon ? Ça coûte 5 €.
"""


def write(tmp_path, name, data):
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    return str(p)


def texts(cues):
    return [c.text for c in cues]


def test_if_utf8_without_bom_reads_silently(tmp_path):
    cues, warnings = read_subtitles(write(tmp_path, "utf-8.srt", TEXT))
    assert texts(cues) == ["Voilà l'été, déjà !", "Où est le garçon ? Ça coûte 5 €."]
    assert [(c.start_ms, c.end_ms) for c in cues] == [(1000, 2500), (2600, 4000)]
    assert warnings == []


def test_if_bom_utf8_is_read_and_the_bom_dropped(tmp_path):
    cues, warnings = read_subtitles(write(tmp_path, "bom-utf-8.srt", b"\xef\xbb\xbf" + TEXT.encode()))
    assert cues[0].index == 1 and cues[0].text.startswith("Voilà")
    assert warnings == []


@pytest.mark.parametrize("enc", ["utf-16", "utf-16-le", "utf-16-be"])
def test_if_utf16_with_or_without_bom_is_read(tmp_path, enc):
    cues, warnings = read_subtitles(write(tmp_path, "utf-16.srt", TEXT.encode(enc)))
    assert texts(cues)[1] == "Où est le garçon ? Ça coûte 5 €."
    if enc != "utf-16":
        assert any("without a byte-order mark" in w for w in warnings)


def test_if_windows_1252_is_detected_checked_and_named(tmp_path):
    # œ, ’ and € exist in Windows-1252 only (0x9C, 0x92, 0x80): Latin-1 would read control codes
    text = TEXT + "\n3\n00:00:04,100 --> 00:00:05,000\nL’œuvre coûte 20 € à l’entrée.\n"
    path = write(tmp_path, "windows-1252.srt", text.encode("cp1252"))
    cues, warnings = read_subtitles(path)
    assert texts(cues)[2] == "L’œuvre coûte 20 € à l’entrée."
    assert any("windows-1252.srt" in w and "Windows-1252" in w for w in warnings)


def test_if_latin1_is_read_with_its_accents(tmp_path):
    cues, warnings = read_subtitles(write(tmp_path, "latin-1.srt", TEXT.encode("latin-1", "replace")))
    assert texts(cues)[0] == "Voilà l'été, déjà !"
    assert any("not UTF-8" in w for w in warnings)


def test_if_an_explicit_wrong_encoding_is_a_clean_error(tmp_path):
    path = write(tmp_path, "windows-1252.srt", TEXT.encode("cp1252"))
    with pytest.raises(SubtitleError, match="cannot be read as utf-8"):
        read_subtitles(path, encoding="utf-8")


def test_if_double_encoded_utf8_is_repaired_with_a_warning(tmp_path):
    mojibake = TEXT.encode("utf-8").decode("cp1252", "replace").encode("utf-8")
    cues, warnings = read_subtitles(write(tmp_path, "double-utf-8.srt", mojibake))
    assert texts(cues)[0] == "Voilà l'été, déjà !"
    assert any("double-encoded" in w for w in warnings)


def test_if_an_empty_file_is_a_clean_error(tmp_path):
    with pytest.raises(SubtitleError, match="empty.srt: the file is empty"):
        read_subtitles(write(tmp_path, "empty.srt", b"\n \n"))


def test_if_binary_garbage_is_refused(tmp_path):
    import numpy as np
    data = np.random.default_rng(7).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    with pytest.raises(SubtitleError, match="garbage.bin.*(binary|not an SRT)"):
        read_subtitles(write(tmp_path, "garbage.bin", data))


def test_if_text_without_any_timing_is_refused(tmp_path):
    with pytest.raises(SubtitleError, match="no cue timing line"):
        read_subtitles(write(tmp_path, "notes.srt", "Bonjour\nCeci n'est pas un sous-titre.\n"))


def test_if_a_200_MB_file_is_refused_before_it_is_read(tmp_path):
    p = tmp_path / "big.srt"
    with open(p, "wb") as f:  # sparse: no 200 MB written to disk
        f.truncate(200_000_000)
    with pytest.raises(SubtitleError, match=r"big.srt: 200.0 MB is too large"):
        read_subtitles(str(p))
    assert os.path.getsize(p) > MAX_BYTES


def test_if_the_size_limit_is_configurable(tmp_path):
    path = write(tmp_path, "big.srt", TEXT * 10)
    with pytest.raises(SubtitleError, match="too large"):
        read_subtitles(path, max_bytes=100)


def test_if_a_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="nothere.srt: cannot open"):
        read_subtitles(str(tmp_path / "nothere.srt"))


def test_if_overlapping_cues_are_trimmed_with_a_warning(tmp_path):
    srt = ("1\n00:00:01,000 --> 00:00:03,000\nPremière.\n\n"
           "2\n00:00:02,500 --> 00:00:04,000\nDeuxième.\n")
    cues, warnings = read_subtitles(write(tmp_path, "overlap.srt", srt))
    assert [(c.start_ms, c.end_ms) for c in cues] == [(1000, 2500), (2500, 4000)]
    assert any("cue 1 (line 2) overlaps cue 2 by 500 ms" in w for w in warnings)


def test_if_cues_with_the_same_start_are_merged_not_lost(tmp_path):
    srt = ("1\n00:00:01,000 --> 00:00:03,000\nPremière.\n\n"
           "2\n00:00:01,000 --> 00:00:02,000\nEn même temps.\n")
    cues, warnings = read_subtitles(write(tmp_path, "overlap.srt", srt))
    assert len(cues) == 1 and "Première." in cues[0].text and "En même temps." in cues[0].text
    assert any("merged" in w for w in warnings)


def test_if_negative_and_zero_durations_are_repaired_and_named(tmp_path):
    srt = ("1\n00:00:05,000 --> 00:00:04,000\nÀ l'envers.\n\n"
           "2\n00:00:06,000 --> 00:00:06,000\nDurée nulle.\n\n"
           "3\n00:00:06,500 --> 00:00:08,000\nNormal.\n")
    cues, warnings = read_subtitles(write(tmp_path, "negative.srt", srt))
    assert texts(cues) == ["À l'envers.", "Durée nulle.", "Normal."]
    assert all(c.end_ms > c.start_ms for c in cues)
    assert cues[1].end_ms <= 6500  # never past the next cue
    assert any("cue 1 (line 2): ends before it starts" in w for w in warnings)
    assert any("cue 2 (line 6): has zero duration" in w for w in warnings)


def test_if_missing_timestamps_are_reported_with_their_text(tmp_path):
    srt = ("1\n00:00:01,000 --> 00:00:02,000\nBonjour.\n\n"
           "2\nTexte sans horaire.\n\n"
           "3\n00:00:03,000 --> \nFin absente.\n\n"
           "4\nxx:00:04,000 --> 00:00:05,000\nHoraire illisible.\n")
    cues, warnings = read_subtitles(write(tmp_path, "missing-timestamps.srt", srt))
    assert texts(cues) == ["Bonjour.", "Fin absente."]
    assert any("line 5" in w and "Texte sans horaire" in w for w in warnings)
    assert any("cue 3 (line 9): has no end time" in w for w in warnings)
    assert any("cue 4 (line 13)" in w and "Horaire illisible" in w for w in warnings)


def test_if_an_invalid_file_keeps_its_good_cues(tmp_path):
    srt = ("1\n00:00:01,000 --> 00:00:02,000\nBon.\n\n"
           "garbage line\n\n2\n00:00:03,000 -> 00:00:04,000\nFlèche courte.\n")
    cues, warnings = read_subtitles(write(tmp_path, "invalid.srt", srt))
    assert texts(cues) == ["Bon.", "Flèche courte."]
    assert any("garbage line" in w for w in warnings)


def test_if_empty_cues_are_skipped_with_a_warning(tmp_path):
    srt = ("1\n00:00:01,000 --> 00:00:02,000\n\n\n"
           "2\n00:00:03,000 --> 00:00:04,000\nTexte.\n")
    cues, warnings = read_subtitles(write(tmp_path, "empty-cue.srt", srt))
    assert texts(cues) == ["Texte."]
    assert any("cue 1 (line 2): empty cue" in w for w in warnings)


def test_if_cues_without_blank_lines_between_them_are_split(tmp_path):
    srt = ("1\n00:00:01,000 --> 00:00:02,000\nUn.\n"
           "2\n00:00:02,000 --> 00:00:03,000\nDeux.\n")
    cues, warnings = read_subtitles(write(tmp_path, "merged.srt", srt))
    assert texts(cues) == ["Un.", "Deux."]
    assert any("no blank line" in w for w in warnings)


def test_if_cues_out_of_order_are_sorted(tmp_path):
    srt = ("2\n00:00:05,000 --> 00:00:06,000\nAprès.\n\n"
           "1\n00:00:01,000 --> 00:00:02,000\nAvant.\n")
    cues, warnings = read_subtitles(write(tmp_path, "order.srt", srt))
    assert texts(cues) == ["Avant.", "Après."]
    assert any("not in time order" in w for w in warnings)


def test_if_webvtt_is_read_with_optional_hours_and_blocks_skipped(tmp_path):
    vtt = ("WEBVTT - journal\nKind: captions\n\nNOTE a comment\nover two lines\n\n"
           "STYLE\n::cue { color: yellow }\n\n"
           "intro\n00:01.000 --> 00:02.500 align:start position:10%\n<v Marie>Bonjour</v> à tous.\n\n"
           "01:00:03.000 --> 01:00:04.000\n<c.yellow>Une heure</c> plus tard.\n")
    cues, warnings = read_subtitles(write(tmp_path, "journal.vtt", vtt))
    assert [(c.start_ms, c.end_ms) for c in cues] == [(1000, 2500), (3603000, 3604000)]
    assert cues[0].text == "<v Marie>Bonjour</v> à tous."
    assert warnings == []


def test_if_loose_srt_time_forms_are_accepted(tmp_path):
    srt = "1\n0:0:1,5 --> 00:00:02.000\nCourt.\n"
    cues, _ = read_subtitles(write(tmp_path, "loose.srt", srt))
    assert cues[0].start_ms == 1005 and cues[0].end_ms == 2000


def test_fmt_ms_writes_srt_times():
    assert fmt_ms(3_723_004) == "01:02:03,004"


def test_if_binary_garbage_without_zero_bytes_is_refused(tmp_path):
    import numpy as np
    data = np.random.default_rng(3).integers(1, 256, 5000, dtype=np.uint8).tobytes()
    with pytest.raises(SubtitleError, match="garbage.bin"):
        read_subtitles(write(tmp_path, "garbage.bin", data))


def test_if_a_utf8_file_with_windows_1252_lines_is_read_line_by_line(tmp_path):
    data = TEXT.encode("utf-8") + "\n3\n00:00:05,000 --> 00:00:06,000\nDéjà collé.\n".encode("cp1252")
    cues, warnings = read_subtitles(write(tmp_path, "mixed.srt", data))
    assert texts(cues) == ["Voilà l'été, déjà !", "Où est le garçon ? Ça coûte 5 €.", "Déjà collé."]
    assert any("mixed.srt: UTF-8 with 1 line(s) in another encoding (line 11)" in w for w in warnings)


def test_if_a_subtitle_format_not_read_is_named_with_how_to_convert_it(tmp_path):
    p = tmp_path / "film.smi"
    p.write_bytes(b"<SAMI>\n<BODY><SYNC Start=1000><P>Bonjour.\n</BODY></SAMI>\n")
    with pytest.raises(SubtitleError) as e:
        read_subtitles(str(p))
    msg = str(e.value)
    assert "film.smi" in msg and "SAMI" in msg and "SRT" in msg and "ffmpeg -i" in msg


@pytest.mark.parametrize("name, data, what", [
    ("film.ttml", b'<?xml version="1.0"?>\n<tt xmlns="http://www.w3.org/ns/ttml"><body/></tt>\n', "no <p>"),
    ("film.scc", b"Scenarist_SCC V1.0\n\n00:00:01:00\t9420 9420\n", "no usable cue"),
    ("film.stl", b"850STL25.01" + bytes(range(256)) * 4, "EBU STL"),
])
def test_if_a_broadcast_file_without_subtitles_is_refused_naming_it(tmp_path, name, data, what):
    p = tmp_path / name
    p.write_bytes(data)
    with pytest.raises(SubtitleError) as e:
        read_subtitles(str(p))
    assert name in str(e.value) and what in str(e.value)


def test_if_srt_milliseconds_of_one_or_two_digits_are_read_as_ffmpeg_reads_them_with_a_warning(tmp_path):
    srt = "1\n00:00:07,5 --> 00:00:08,25\nBonjour.\n\n2\n00:00:09,050 --> 00:00:10,000\nSalut.\n"
    cues, warnings = read_subtitles(write(tmp_path, "short.srt", srt))
    assert [(c.start_ms, c.end_ms) for c in cues] == [(7005, 8025), (9050, 10000)]   # ffmpeg: 7.005 --> 8.025
    assert len(warnings) == 1 and "short.srt: line 2" in warnings[0] and "00:00:07,500" in warnings[0]


def test_if_webvtt_milliseconds_of_one_digit_are_read_like_srt(tmp_path):
    vtt = "WEBVTT\n\n00:07.5 --> 00:08.250\nBonjour.\n"
    cues, warnings = read_subtitles(write(tmp_path, "short.vtt", vtt))
    assert [(c.start_ms, c.end_ms) for c in cues] == [(7005, 8250)]
    assert len(warnings) == 1 and "short.vtt: line 3" in warnings[0]


def test_if_a_webvtt_cue_glued_to_the_header_is_kept(tmp_path):
    p = tmp_path / "glued.vtt"
    p.write_text("WEBVTT\nKind: captions\n00:00:01.000 --> 00:00:02.000\nCollé à l'en-tête.\n\n"
                 "00:00:03.000 --> 00:00:04.000\nSuite.\n", encoding="utf-8")
    cues, _ = read_subtitles(str(p))
    assert [(c.start_ms, c.text) for c in cues] == [(1000, "Collé à l'en-tête."), (3000, "Suite.")]


def test_if_line_ends_converted_twice_cr_cr_lf_read_as_one_line_end(tmp_path):
    p = tmp_path / "twice.srt"
    p.write_bytes(b"1\r\r\n00:00:01,000 --> 00:00:02,000\r\r\nBonjour.\r\r\n\r\r\n"
                  b"2\r\r\n00:00:03,000 --> 00:00:04,000\r\r\nSalut.\r\r\n")
    cues, warnings = read_subtitles(str(p))
    assert [(c.index, c.text) for c in cues] == [(1, "Bonjour."), (2, "Salut.")] and not warnings


def test_if_windows_1252_with_only_curly_apostrophes_and_ellipses_is_not_read_as_dos_850(tmp_path):
    p = tmp_path / "apostrophes.srt"
    p.write_bytes("1\n00:00:01,000 --> 00:00:02,000\nC’est vrai… et l’autre ?\n".encode("cp1252"))
    cues, warnings = read_subtitles(str(p))
    assert cues[0].text == "C’est vrai… et l’autre ?"               # not "CÆest vraià et lÆautre ?"
    assert "Windows-1252" in warnings[0]


def test_if_times_that_look_like_a_timecode_s_frames_are_read_as_ms_with_a_warning(tmp_path):
    p = tmp_path / "timecode.srt"
    p.write_text("1\n00:00:01:12 --> 00:00:03:00\nBonjour.\n\n2\n00:00:04:000 --> 00:00:05:000\nSalut.\n",
                 encoding="utf-8")
    cues, warnings = read_subtitles(str(p))
    assert [c.start_ms for c in cues] == [1012, 4000]
    assert len(warnings) == 1 and "line 2" in warnings[0] and "00:00:01:12" in warnings[0] and "frames" in warnings[0]


def test_if_arrows_a_word_processor_made_are_read(tmp_path):
    p = tmp_path / "arrows.srt"
    p.write_text("1\n00:00:01,000 — > 00:00:02,000\nBonjour.\n\n2\n00:00:03,000 -- > 00:00:04,000\nSalut.\n\n"
                 "3\n00:00:05,000 –> 00:00:06,000\nAu revoir.\n", encoding="utf-8")
    cues, warnings = read_subtitles(str(p))
    assert [(c.start_ms, c.end_ms) for c in cues] == [(1000, 2000), (3000, 4000), (5000, 6000)] and not warnings


PEERS = os.path.join(os.path.dirname(__file__), "data", "peers")


def test_if_a_valid_webvtt_file_with_no_cues_is_told_so_not_that_it_is_not_webvtt():
    path = os.path.join(PEERS, "webvtt-py-0.6.0", "no_captions.vtt")      # "WEBVTT" and nothing else
    with pytest.raises(SubtitleError) as e:
        read_subtitles(path)
    msg = str(e.value)
    assert "no_captions.vtt" in msg and "a WebVTT file with no cues" in msg and "not an SRT" not in msg


def test_if_a_youtube_subviewer_file_is_read_as_webvtt_py_reads_it():
    import webvtt
    path = os.path.join(PEERS, "webvtt-py-0.6.0", "sample.sbv")
    cues, _ = read_subtitles(path)
    peer = webvtt.from_sbv(path)
    assert [(c.start_ms, c.text) for c in cues] == [(p.start_time.in_milliseconds(), p.text) for p in peer]
