"""cuecast.material.recorded: recorded Debian material found, fetched once, read with its texts."""

import gzip

import numpy as np
import pytest

from cuecast.material import recorded


def test_shipped_prompts_have_their_texts_and_a_plausible_reading_rate():
    prompts = recorded.shipped_speech()
    assert len(prompts) == 10
    for u in prompts:
        x = recorded.load(u.path, sample_rate=16000)
        seconds = len(x) / 16000
        assert x.shape[1] == 1 and np.abs(x).max() > 0.05
        assert 8 < len(u.text) / seconds < 25, u.name     # characters per second of read French


@pytest.mark.slow
def test_shipped_music_is_twenty_seconds_of_stereo():
    for name, path in recorded.shipped_music().items():
        x = recorded.load(path)
        assert x.shape[1] == 2 and abs(len(x) / 48000 - 20) < 0.1, name


def test_asterisk_texts_skip_noises_and_drop_remarks(tmp_path, monkeypatch):
    doc = tmp_path / recorded.ASTERISK_TEXTS
    doc.parent.mkdir(parents=True)
    with gzip.open(doc, "wt", encoding="utf-8") as f:
        f.write("; Core Asterisk Sounds in French\n\nbeeperr: (ahooga)\ntt-monkeys: [Son de singes]\n"
                "for: Pour (emphase)\ndictate/pause: pause\n")
    monkeypatch.setattr(recorded, "package_root", lambda package: tmp_path)
    assert recorded._asterisk_texts() == {"for": "Pour", "dictate/pause": "pause"}


def test_ktuberling_names_read_as_french_words():
    assert recorded._ktuberling_text("egypte_ane") == "âne"
    assert recorded._ktuberling_text("boucle-d-oreille") == "boucle d'oreille"
    assert recorded._ktuberling_text("noel_branche-de-gui") == "branche de gui"


def test_a_missing_package_is_fetched_once_into_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CUECAST_MATERIAL_CACHE", str(tmp_path))
    monkeypatch.setattr(recorded, "_installed", lambda package: False)
    fetched = []

    def fetch(package, into):
        fetched.append(package)
        (into / "usr").mkdir(parents=True)

    monkeypatch.setattr(recorded, "_fetch", fetch)
    assert recorded.package_root("wesnoth-1.16-music") == tmp_path / "wesnoth-1.16-music"
    recorded.package_root("wesnoth-1.16-music")
    assert fetched == ["wesnoth-1.16-music"]


def test_no_apt_says_what_to_do(tmp_path, monkeypatch):
    monkeypatch.setattr(recorded.shutil, "which", lambda cmd: None)
    with pytest.raises(recorded.MaterialUnavailable, match="install the Debian package"):
        recorded._fetch("wesnoth-1.16-music", tmp_path / "x")
