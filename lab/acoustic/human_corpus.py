"""Recorded human speech for the acoustic model's training, labelled by Viterbi training.

Armelle Desjardins reading Asterisk's French prompts (Debian's ``asterisk-prompt-fr-armelle``,
France French, GSM 8 kHz, BSD-style licence): a
human voice of none of the test sources (the bench's human voices are June, Canadian French, and
ktuberling's man). The prompts' texts are those of ``asterisk-core-sounds-fr``'s list (the same
prompt names; where Armelle said something else the alignment's confidence is low and the
recording is left out).

Labels: the prompt's phonemes (the front end's transcription) force-aligned on the recording with
the current acoustic model (``encoder.acoustic.force_align``, the whole prompt as its window);
the model trained on these labels aligns them again (flat-start HMM training, one or two rounds).
Nothing of the test voices' hand-checked onsets is used.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass

import numpy as np

from encoder import acoustic, vad

ARMELLE_DEB = "asterisk-prompt-fr-armelle"
#: the package conflicts with asterisk-core-sounds-fr (both provide asterisk-prompt-fr): it is
#: downloaded with apt and unpacked here rather than installed
CACHE = os.path.join(os.path.expanduser("~"), ".cache", "cuecast", "armelle")
SR = 16000


@dataclass
class Labelled:
    name: str
    samples: np.ndarray                # 16 kHz
    phonemes: list[tuple[str, int, int]]  # chart symbol, start and end sample
    confidence: float


def decode(path: str) -> np.ndarray:
    from codec.media import ffmpeg_exe
    fmt = ["-f", "gsm"] if path.endswith(".gsm") else []
    r = subprocess.run([ffmpeg_exe(), "-v", "error", *fmt, "-i", path, "-ar", str(SR), "-ac", "1", "-f", "f32le", "-"],
                       capture_output=True, check=True)
    return np.frombuffer(r.stdout, np.float32).copy()


def armelle_dir() -> str:
    """Where Armelle's prompts are: unpacked from the Debian package (fetched with apt once)."""
    import glob
    d = os.path.join(CACHE, "usr", "share", "asterisk", "sounds", "fr")
    if not glob.glob(os.path.join(d, "*.gsm")):
        os.makedirs(CACHE, exist_ok=True)
        try:
            subprocess.run(["apt-get", "download", ARMELLE_DEB], cwd=CACHE, check=True, capture_output=True)
            deb = sorted(glob.glob(os.path.join(CACHE, ARMELLE_DEB + "_*.deb")))[-1]
            subprocess.run(["dpkg-deb", "-x", deb, CACHE], check=True, capture_output=True)
        except (OSError, subprocess.CalledProcessError, IndexError) as e:
            from cuecast.material.human import RecordingsMissing
            raise RecordingsMissing(f"cannot fetch {ARMELLE_DEB} with apt-get download ({e})") from None
    return d


def armelle() -> list[tuple[str, str, str]]:
    """(name, path, text) of every Armelle prompt with a text."""
    from cuecast.material.human import asterisk_texts
    d = armelle_dir()
    texts = asterisk_texts()
    out = []
    for f in sorted(os.listdir(d)):
        name = f.rsplit(".", 1)[0]
        if f.endswith(".gsm") and name in texts:
            out.append((name, os.path.join(d, f), texts[name]))
    return out


def _words(text: str) -> tuple[list[str], list[bool]]:
    from encoder import frontend
    syms, ends = [], []
    for g in frontend.analyze_text(text):
        for w in g.words:
            for k, p in enumerate(w.phonemes):
                syms.append(p)
                ends.append(k == len(w.phonemes) - 1)
    return syms, ends


def label(model: acoustic.Model, items: list[tuple[str, str, str]]) -> list[Labelled]:
    """Force-align each recording's text with ``model``: its phonemes' sample intervals."""
    out = []
    for name, path, text in items:
        x = decode(path)
        syms, ends = _words(text)
        if not syms or len(x) < SR // 2:
            continue
        lp = model.log_posteriors(acoustic.features(x))
        if len(lp) < 2 * len(syms) + 2:
            continue
        vp = vad.detector("silero").probabilities(x)[:len(lp)]
        fa = acoustic.force_align(lp, syms, ends, np.pad(vp, (0, len(lp) - len(vp))))
        ph = [(s, a * SR // 1000, b * SR // 1000) for s, a, b in zip(syms, fa.starts, fa.ends)]
        out.append(Labelled(name, x, ph, fa.confidence))
    return out
