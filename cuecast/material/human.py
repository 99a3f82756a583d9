"""Recorded human French speech with its text and hand-checked phoneme onsets: the timing
bench's human voices.

input:  Debian's recordings, installed on the machine (the bench installs them when it runs as
        root: ``apt-get install asterisk-core-sounds-fr-wav ktuberling-data``);
output: ``Source``s (``cuecast.material.voices``) whose ``speak`` returns a recording, its text,
        and its phonemes (the front end's transcription of the text) with the onsets that were
        checked by hand; the others have start -1 (said, not timed) and count for nothing.

``asterisk-fr``   asterisk-core-sounds-fr (CC-BY-SA-3.0, Digium): "June", a Canadian-French
                  woman reading telephone prompts, 8 kHz 16-bit; the package's
                  ``core-sounds-fr.txt`` gives each prompt's text.
``ktuberling-fr`` ktuberling-data (GPL-2+, KDE): single French words ("chapeau", "cravate"...)
                  read by a man, 22/44 kHz; the file name is the word.

How the onsets were checked (``data/human_onsets.tsv``, one line per labelled phoneme: source,
file, phoneme index in the transcription, symbol, onset ms): each recording was drawn as a
spectrogram (5 ms hop, 0-8 kHz) with its waveform and a 10 ms grid, with the transcription's
phonemes (``python -m lab.human_labels``); the onsets that a spectrogram shows unambiguously (a
stop's closure, the start of voicing after a burst, a voiceless fricative or silence, a
fricative's noise, a nasal's murmur) were read by eye (about +-5 ms) and written down.
Transitions that cannot be seen (glides into vowels, vowel to vowel, most /ʁ/) were left untimed. Nothing of the aligner took part in it. The recordings are not shipped (their
licences differ from ours); the onsets are ours.
"""

from __future__ import annotations

import gzip
import os
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from .voices import Source, Spoken

ASTERISK_DIR = "/usr/share/asterisk/sounds/fr_CA_f_June"
ASTERISK_TEXT = "/usr/share/doc/asterisk-core-sounds-fr/core-sounds-fr.txt.gz"
KTUBERLING_DIR = "/usr/share/ktuberling/sounds/fr"
DEBIAN_PACKAGES = {"asterisk-fr": ("asterisk-core-sounds-fr-wav", "asterisk-core-sounds-fr"),
                   "ktuberling-fr": ("ktuberling-data",)}


#: ktuberling's file names lose accents and apostrophes: the words as written
KTUBERLING_TEXT = {"boucle-d-oreille": "boucle d'oreille", "egypte_ane": "âne", "lune_fusee": "fusée",
                   "lune_etoile": "étoile", "lune_planete": "planète", "lune_hotel": "hôtel",
                   "noel_comete": "comète", "papillons_coeur": "cœur", "egypte_garcon": "garçon",
                   "noel_paquet-cadeau": "paquet cadeau", "lune_etoile-filante": "étoile filante"}


class RecordingsMissing(RuntimeError):
    pass


@dataclass
class Recording:
    source: str
    file: str
    text: str
    path: str


def ensure_installed(source: str, log=print) -> None:
    """Install ``source``'s Debian packages when they are missing and we are root (the bench does)."""
    import shutil
    import subprocess
    need = [p for p in DEBIAN_PACKAGES[source]
            if subprocess.run(["dpkg", "-s", p], capture_output=True).returncode != 0] \
        if shutil.which("dpkg") else []
    if not need:
        return
    if os.geteuid() != 0 or not shutil.which("apt-get"):
        log(f"  {source}: needs {' '.join(need)} (apt-get install as root); skipped")
        return
    log(f"  {source}: installing {' '.join(need)}")
    subprocess.run(["apt-get", "-o", "DPkg::Lock::Timeout=600", "install", "-y", "-q", *need],
                   capture_output=True, env=dict(os.environ, DEBIAN_FRONTEND="noninteractive"))


@lru_cache(maxsize=1)
def labels() -> dict[tuple[str, str], dict[int, tuple[str, int]]]:
    """(source, file) -> {phoneme index: (symbol, onset ms)} from ``data/human_onsets.tsv``."""
    out: dict[tuple[str, str], dict[int, tuple[str, int]]] = {}
    path = resources.files(__package__).joinpath("data/human_onsets.tsv")
    if not path.is_file():
        return out
    for line in path.read_text("utf-8").splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        src, f, idx, sym, ms = line.split("\t")[:5]
        out.setdefault((src, f), {})[int(idx)] = (sym, int(ms))
    return out


def asterisk_texts() -> dict[str, str]:
    """Prompt name -> its French text, from the package's list (descriptions in brackets left out)."""
    if not os.path.exists(ASTERISK_TEXT):
        raise RecordingsMissing(f"{ASTERISK_TEXT} is missing: apt-get install asterisk-core-sounds-fr")
    out = {}
    with gzip.open(ASTERISK_TEXT, "rt", encoding="utf-8") as f:
        for line in f:
            if ":" not in line or line.startswith(";"):
                continue
            name, _, text = line.partition(":")
            text = text.strip().strip("“”\"")
            if text and not text.startswith(("[", "(")):
                out[name.strip()] = text
    return out


def recordings(source: str) -> list[Recording]:
    """Every recording of ``source`` that has a text (labelled or not)."""
    if source == "asterisk-fr":
        texts = asterisk_texts()
        return [Recording(source, n, t, os.path.join(ASTERISK_DIR, n + ".wav")) for n, t in sorted(texts.items())
                if os.path.exists(os.path.join(ASTERISK_DIR, n + ".wav"))]
    if source == "ktuberling-fr":
        if not os.path.isdir(KTUBERLING_DIR):
            raise RecordingsMissing(f"{KTUBERLING_DIR} is missing: apt-get install ktuberling-data")
        out = []
        for f in sorted(os.listdir(KTUBERLING_DIR)):
            if f.endswith(".wav"):
                word = KTUBERLING_TEXT.get(f[:-4], f[:-4].split("_", 1)[-1].replace("-", " "))
                out.append(Recording(source, f[:-4], word, os.path.join(KTUBERLING_DIR, f)))
        return out
    raise KeyError(source)


def transcription(text: str) -> list[str]:
    """The front end's phonemes of ``text`` (what the labels' indices count)."""
    from encoder import frontend
    return [p for g in frontend.analyze_text(text) for w in g.words for p in w.phonemes]


def load(rec: Recording) -> tuple[np.ndarray, int]:
    import soundfile as sf
    x, sr = sf.read(rec.path, dtype="float32", always_2d=True)
    return x.mean(axis=1), sr


class Recorded(Source):
    kind = "human"

    def __init__(self, name: str, licence: str, held_out: bool):
        self.name, self.licence, self.held_out = name, licence, held_out
        self._recs: dict[str, Recording] | None = None

    def _labelled(self) -> dict[str, Recording]:
        # per instance (an lru_cache on the method held one entry for all instances, and kept them alive)
        if self._recs is None:
            recs = {r.text: r for r in recordings(self.name) if (self.name, r.file) in labels()}
            if not recs:
                raise RecordingsMissing(f"no labelled recording of {self.name} is installed")
            self._recs = recs
        return self._recs

    def voices(self) -> list[str]:
        return [self.name]

    def sentences(self) -> list[str]:
        return sorted(self._labelled())

    def speak(self, text: str, rng: np.random.Generator, voice: str | None = None) -> Spoken:
        rec = self._labelled()[text]
        x, sr = load(rec)
        lab = labels()[(self.name, rec.file)]
        ph = []
        for k, s in enumerate(transcription(text)):
            if k in lab:
                ms = lab[k][1]
                ph.append((s, ms * sr // 1000, ms * sr // 1000 + 1))
            else:
                ph.append((s, -1, -1))
        return Spoken(x, sr, ph, self.name, text)


def sources() -> dict[str, Source]:
    # June served to calibrate the acoustic aligner's trust measure (never to train it): not held out
    return {"asterisk-fr": Recorded("asterisk-fr", "CC-BY-SA-3.0 (Digium)", held_out=False),
            "ktuberling-fr": Recorded("ktuberling-fr", "GPL-2+ (KDE)", held_out=True)}
