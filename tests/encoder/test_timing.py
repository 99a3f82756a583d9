"""encoder.timing and `cuecast score`: subtitles (+ audio) -> a sound gestural score."""

import json

import numpy as np
import pytest
import soundfile as sf

from cuecast.material.timed import make_programme, onset_errors
from codec import phasing
from codec.score import Score
from cuecast.cli import main as cli
from encoder import frontend, timing


@pytest.fixture(scope="module")
def material(tmp_path_factory):
    d = tmp_path_factory.mktemp("timing")
    P = make_programme(31, 24, bed="noise", merge_prob=0.5)
    srt = d / "prog.srt"
    srt.write_text(P.srt(), encoding="utf-8")
    wav = d / "prog.wav"
    sf.write(wav, P.samples, P.sample_rate)
    return P, srt, wav


def errors(P, score):
    return onset_errors(P.truth(), [(p.symbol, p.start_ms, p.end_ms) for p in score.phonemes])


def test_audio_alignment_beats_the_duration_model_and_gives_a_sound_score(material):
    P, srt, _ = material
    an = frontend.analyze_subtitles(str(srt))
    s_audio, rep = timing.score_analysis(an, P.samples, P.sample_rate)
    s_dur, rep_d = timing.score_analysis(an)
    assert rep.n_audio == len(P.cues) and rep_d.n_audio == 0
    ea, ed = errors(P, s_audio), errors(P, s_dur)
    assert len(ea) > 0.9 * len(P.truth())
    assert np.median(ea) <= 30 and np.percentile(ea, 95) <= 80
    assert np.median(ed) > 2 * np.median(ea)
    for s in (s_audio, s_dur):
        assert phasing.check(s.keys) == []
        assert all(p.start_ms <= q.start_ms for p, q in zip(s.phonemes, s.phonemes[1:]))
        again = Score.from_json(json.loads(s.dumps()))
        assert again.to_json() == s.to_json()
    assert all(c.alignment == "duration" and "no audio" in c.note for c in s_dur.cues)


def test_a_cue_with_no_speech_under_it_falls_back_and_says_so(material, tmp_path):
    P, srt, _ = material
    end = P.utterances[-1].end_ms
    extra = f"\n{len(P.cues) + 1}\n{_t(end + 900)} --> {_t(end + 2200)}\nEncore un mot.\n"
    path = tmp_path / "extra.srt"
    path.write_text(P.srt() + extra, encoding="utf-8")
    score, rep = timing.score_analysis(frontend.analyze_subtitles(str(path)), P.samples, P.sample_rate)
    last = score.cues[-1]
    assert last.alignment == "duration" and "no speech" in last.note
    n_last = sum(len(w.phonemes) for w in frontend.analyze_text("Encore un mot.")[0].words)
    tail = score.phonemes[-n_last:]
    assert tail[0].start_ms >= end + 900 - 1
    assert phasing.check(score.keys) == []


def test_attina_timing_is_used_when_asked(material):
    P, srt, _ = material
    an = frontend.analyze_subtitles(str(srt))
    s, _ = timing.score_analysis(an, timing="attina")
    assert s.timing == "attina"
    k = next(k for k in s.keys if k.kind == "CV")
    # Attina: the shape reaches its target at the acoustic onset A1
    assert k.shape_target_ms == s.phonemes[k.first_phoneme].start_ms


def test_cli_writes_the_score_and_reports_json(material, tmp_path, capsys):
    P, srt, wav = material
    out = tmp_path / "s.json"
    assert cli(["score", "--subs", str(srt), "--audio", str(wav), "--json", "-o", str(out)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["aligned_to_audio"] == len(P.cues)
    s = Score.load(str(out))
    assert len(s.phonemes) == rep["phonemes"] and s.cues[0].alignment == "audio"


def test_cli_errors_are_one_line_without_traceback(tmp_path, capsys):
    assert cli(["score", "--subs", str(tmp_path / "none.srt"), "-o", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "none.srt" in err and "Traceback" not in err


def _t(ms):
    h, ms = divmod(ms, 3600000)
    m, ms = divmod(ms, 60000)
    s, ms = divmod(ms, 1000)
    return f"{h:02d}:{m:02d}:{s:02d},{ms:03d}"


def test_past_the_end_names_the_cues_the_programme_never_reaches_and_refuses_when_none_is_in_it():
    from codec.errors import InputError
    from codec.score import CueInfo, Score
    from encoder.timing import past_the_end
    sc = Score(cues=[CueInfo(1, 500, 3000, "Bonjour."), CueInfo(2, 9000, 14000, "Il pleut."),
                     CueInfo(3, 20000, 22000, "Au revoir."), CueInfo(4, 21000, 22000, "")])
    w = past_the_end(sc, 11000, "s.srt")
    assert len(w) == 2
    assert "cue 3" in w[0] and "Au revoir" in w[0] and "00:00:11,000" in w[0] and "cue 4" not in w[0]
    assert "cue 2" in w[1] and "runs past the end" in w[1]
    assert past_the_end(sc, 30000, "s.srt") == []
    assert past_the_end(Score(cues=[CueInfo(1, 500, 11500, "Bonjour.")]), 11000, "s.srt") == []  # within the slack
    with pytest.raises(InputError, match="every cue starts after the end"):
        past_the_end(sc, 400, "s.srt")


def test_subtitle_offset_is_how_late_the_sound_starts_in_the_file():
    from codec.probe import MediaInfo, StreamInfo
    from encoder.timing import subtitle_offset_ms

    def info(v, a):
        return MediaInfo("p.mp4", "mp4", "mp4", 1, 10000, 0, None,
                         (StreamInfo(0, "video", 0, "h264", start_ms=v), StreamInfo(1, "audio", 0, "aac", start_ms=a)))
    assert subtitle_offset_ms(info(0, 1979)) == 1979
    assert subtitle_offset_ms(info(1400, 1379)) == 0          # a transport stream: the sound first
    assert subtitle_offset_ms(info(None, None)) == 0


def test_shifted_cues_keep_their_text_and_never_go_before_zero(tmp_path):
    p = tmp_path / "s.srt"
    p.write_text("1\n00:00:01,000 --> 00:00:02,500\n[Musique]\n\n2\n00:00:03,000 --> 00:00:04,000\nBonjour.\n",
                 encoding="utf-8")
    an = frontend.analyze_subtitles(str(p))
    sh = an.shifted(1500)
    assert [(c.start_ms, c.end_ms, c.text) for c in sh.cues] == [(0, 1000, ""), (1500, 2500, "Bonjour.")]
    assert (sh.cues[0].events[0].start_ms, sh.cues[0].events[0].end_ms) == (0, 1000)
    assert an.cues[1].start_ms == 3000 and an.shifted(0) is an
