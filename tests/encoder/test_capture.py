"""encoder.capture: a cuer's motion capture read, fitted and recognized (a reference cuer's capture,
sentences the recognizer was not trained on, markers dropped and mislabelled, at 100 Hz)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from codec.cuer import c3d_io, models, recognize
from codec.errors import InputError
from cuecast.material.capture import DROPPED, reference_capture, sentence_score
from encoder import capture

#: corpus-3 sentences of the test split (the recognizer trains on 0-67)
SENTENCES = [140, 141]


@pytest.fixture(scope="module")
def cap_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("capture")
    score = sentence_score(SENTENCES)
    # twice the usual label swaps: mislabelled markers for a few frames, several a second
    return reference_capture(score, d / "interpreter.c3d", rate_hz=100, swap_rate_per_s=0.5), score


@pytest.mark.slow
def test_a_vicon_style_capture_is_read_with_its_dropped_markers_named(cap_file):
    path, _ = cap_file
    _, labels, rate = c3d_io.read(path)
    assert labels[0].startswith("Interpreter:") and rate == 100
    cap = capture.read_capture(path)
    assert cap.markers.shape[1:] == (113, 3) and cap.rate_hz == 100
    assert sorted(cap.missing) == sorted(DROPPED) and cap.unknown == []
    assert np.isnan(cap.markers[:, 1]).all()                        # hand:boh_center, never seen


def test_a_capture_with_other_names_is_read_through_a_name_map(cap_file, tmp_path):
    path, _ = cap_file
    m, labels, rate = c3d_io.read(path)
    odd = [f"M{k:03d}" for k in range(len(labels))]
    c3d_io.write(tmp_path / "odd.c3d", m, odd, rate)
    with pytest.raises(InputError, match=r"odd.c3d: no hand marker.*--capture-names"):
        capture.read_capture(tmp_path / "odd.c3d")
    tsv = tmp_path / "names.tsv"
    tsv.write_text("".join(f"{o}\t{l.split(':', 1)[1]}\n" for o, l in zip(odd, labels)), encoding="utf-8")
    cap = capture.read_capture(tmp_path / "odd.c3d", str(tsv))
    assert sorted(cap.missing) == sorted(DROPPED)


@pytest.mark.slow
def test_the_models_fitted_to_the_capture_give_the_cuers_markers(cap_file):
    path, _ = cap_file
    cap = capture.read_capture(path)
    mod = models.load()
    track, fit = capture.p_track(cap, mod, 25, cap.duration_ms * 25 // 1000)
    clean = cap.truth["markers"]
    idx = np.rint(np.arange(len(track)) * 1000 / 25 * cap.rate_hz / 1000).astype(int)
    err = np.linalg.norm(mod.generate(track) - clean[idx], axis=-1)
    assert np.nanmean(err) < 1.5, np.nanmean(err)                    # dropped markers included, filled in
    assert 0 < fit.rejected_share < 0.02 and fit.outside_capture == 0


@pytest.mark.slow
def test_the_keys_are_recognized_from_the_capture_as_the_paper_recognizes_them(cap_file):
    path, _ = cap_file
    cap = capture.read_capture(path)
    keys = capture.recognize_keys(cap, models.load(), recognize.load())
    ag = capture.compare(cap.given_keys, keys)
    assert ag.matched >= 0.95 * ag.reference_keys and ag.extra <= 0.1 * ag.reference_keys, ag
    assert ag.shape_share >= 0.98 and ag.placement_share >= 0.96, ag  # the paper: 98.78 % / 96.76 %
    g, r = capture.speech_keys(cap.given_keys), capture.speech_keys(keys)
    dt = [abs(r[y].placement_target_ms - g[x].placement_target_ms) for x, y in ag.pairs]
    assert np.median(dt) < 40


def test_the_k_layer_keeps_what_the_subtitles_know_of_each_captured_key():
    from codec.score import KeyGesture
    sub = [KeyGesture(4, 2, "CV", ["b", "ɔ̃"], "bon", 0, 0, 900, 1000, 1100, 900, 1000, 1100),
           KeyGesture(3, 1, "C", ["s"], "bon", 2, 0, 1100, 1200, 1300, 1100, 1200, 1300),
           KeyGesture(6, 1, "CV", ["w", "a"], "soir", 3, 0, 1300, 1400, 1500, 1300, 1400, 1500)]
    cap = [KeyGesture(4, 2, "CV", [], "", -1, 0, 910, 1010, 1110, 910, 1010, 1110),      # the same key
           KeyGesture(5, 1, "CV", [], "", -1, 0, 1310, 1420, 1500, 1310, 1420, 1500),    # another shape
           KeyGesture(2, 3, "CV", [], "", -1, 0, 2500, 2600, 2700, 2500, 2600, 2700)]    # the interpreter's own
    ag = capture.compare(sub, cap)
    assert (ag.matched, ag.shapes_equal, ag.placements_equal, ag.missed, ag.extra) == (2, 1, 2, 1, 1)
    k = capture.merged_keys(sub, cap)
    assert [(x.shape, x.placement, x.phonemes, x.placement_target_ms) for x in k] == [
        (4, 2, ["b", "ɔ̃"], 1010), (5, 1, ["w", "a"], 1420), (2, 3, [], 2600)]


@pytest.mark.slow
def test_encode_with_a_capture_carries_the_captured_cuer_and_decode_draws_it(cap_file, tmp_path):
    from codec.score import Score
    from cuecast.material.programmes import sync_programme
    path, _ = cap_file
    cap = capture.read_capture(path)
    prog = tmp_path / "prog.mp4"
    sync_programme(prog, duration_ms=cap.duration_ms, size=(320, 240), second_audio=False,
                   subtitles_track=False, chapters=False)
    out, got = tmp_path / "cued.mp4", tmp_path / "got.json"
    run = lambda *a: subprocess.run([sys.executable, "-m", "cuecast.cli", "-q", *a, "--json"],
                                    capture_output=True, text=True)
    r = run("encode", str(prog), "--capture", str(path), "-o", str(out), "--video-preset", "ultrafast")
    assert r.returncode in (0, 4), r.stderr
    rep = json.loads(r.stdout)
    assert rep["carriers"] == ["audio", "video"] and sorted(rep["capture"]["markers_missing"]) == sorted(DROPPED)
    assert rep["layers"]["video"]["P"]["never_sent"] == 0 and rep["capture"]["keys_recognized"] >= 30
    assert any("no subtitles" in w for w in rep["warnings"])
    r = run("decode", str(out), "--score", str(got), "--c3d", str(tmp_path / "drawn.c3d"))
    assert r.returncode == 0, r.stderr
    dec = json.loads(r.stdout)
    assert dec["cuer_from"] == "P layer"
    drawn, _, rate = c3d_io.read(tmp_path / "drawn.c3d")
    idx = np.clip(np.rint(np.arange(len(drawn)) * cap.rate_hz / rate).astype(int), 0, len(cap.markers) - 1)
    assert np.nanmean(np.linalg.norm(drawn - cap.truth["markers"][idx], axis=-1)) < 2.5
    ag = capture.compare(cap.given_keys, Score.load(got).keys)
    assert ag.shape_share >= 0.98 and ag.placement_share >= 0.96 and ag.matched >= 0.95 * ag.reference_keys
