"""`cuecast review` (cuecast/commands/review.py): help, errors without a traceback, and a real run."""

from __future__ import annotations

import pytest
import json
import signal
import subprocess
import sys
import urllib.request

from .conftest import FLAGGED

pytestmark = pytest.mark.slow


def cuecast(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "cuecast.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_help_names_the_options():
    r = cuecast("review", "--help")
    assert r.returncode == 0
    for opt in ("--subs", "--lexicon", "--port", "--no-browser", "--json"):
        assert opt in r.stdout


def test_a_missing_file_is_one_line_naming_it(tmp_path, sample):
    r = cuecast("review", str(tmp_path / "nothing.mp4"), "--subs", str(sample.subs), "--no-browser")
    assert r.returncode != 0 and "nothing.mp4" in r.stderr and "Traceback" not in r.stderr
    r = cuecast("review", str(sample.programme), "--subs", str(tmp_path / "none.srt"), "--no-browser")
    assert r.returncode != 0 and "none.srt" in r.stderr and "Traceback" not in r.stderr


def test_a_bad_lexicon_line_is_named_with_its_line(tmp_path, sample):
    lex = tmp_path / "bad.tsv"
    lex.write_text("# ok\nKowalczyk\tkɔvalθik\n", "utf-8")
    r = cuecast("review", str(sample.programme), "--subs", str(sample.subs), "--lexicon", str(lex),
                "--no-browser", "--no-audio", "--no-pictures")
    assert r.returncode != 0 and "bad.tsv:2" in r.stderr and "Traceback" not in r.stderr


def test_it_serves_the_review_until_interrupted(tmp_path, sample):
    lex = tmp_path / "lex.tsv"
    p = subprocess.Popen([sys.executable, "-m", "cuecast.cli", "review", str(sample.programme), "--subs",
                          str(sample.subs), "--lexicon", str(lex), "--port", "0", "--no-browser",
                          "--no-pictures", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        text = ""
        while True:   # the command prints its address as one JSON object, then serves
            line = p.stdout.readline()
            assert line, p.stderr.read()
            text += line
            if line.startswith("}"):
                break
        first = json.loads(text)
        assert first["url"].startswith("http://127.0.0.1:") and first["cues"] == 3 and first["flags"] >= 2
        with urllib.request.urlopen(first["url"] + "api/cues", timeout=60) as r:
            cues = json.loads(r.read())["cues"]
        assert any(w["text"] == FLAGGED for g in cues[0]["groups"] for w in g["words"])
        req = urllib.request.Request(first["url"] + "api/lexicon", method="POST",
                                     data=json.dumps({"word": FLAGGED, "phonemes": "kɔvalʃik"}).encode(),
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=60) as r:
            assert json.loads(r.read())["changed"] == [1, 3]
        assert f"{FLAGGED}\tk ɔ v a l ʃ i k" in lex.read_text("utf-8")
    finally:
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    assert p.returncode == 0 and "Traceback" not in err
