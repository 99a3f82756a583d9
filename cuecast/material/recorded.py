"""Recorded French speech and music from Debian packages: material cuecast did not make.

The benches and the held-out tests need speech and music that no part of cuecast
generated. Debian ships some under free licences; this module finds them, fetches
and unpacks them when they are missing, and reads them as float samples.

    source        kind    package(s)                                   licence
    asterisk      speech  asterisk-core-sounds-fr-g722 (+ -fr: texts)  CC-BY-SA-3.0
    ktuberling    speech  ktuberling-data                              GPL-2+
    wesnoth       music   wesnoth-1.16-music                           GPL-2+
    singularity   music   singularity-music                            CC-BY-SA-3.0

- asterisk: Canadian-French telephone prompts read by one professional female voice
  ("June"), 16 kHz G.722 (wideband to 7 kHz), about 520 prompts from one word to a
  paragraph; the texts are the package's own ``core-sounds-fr.txt``. The texts were
  written for the recording, not from it: a few have typos ("présentemnet") and the
  reading may differ from them by a word. Non-speech entries ("[ascending tones]",
  "(beep)") are left out, remarks in parentheses are removed from the texts.
- ktuberling: single French words and short phrases of the KTuberling game, one
  voice, 8 kHz (telephone band). The text is the file's name; accents restored
  from ``KTUBERLING_WORDS``.
- wesnoth: orchestral game music (strings, brass, percussion; dense and sparse pieces).
- singularity: electronic and ambient game music (sustained pads, beats).

Where the packages are: installed by dpkg (``/usr/share/...``), else in the cache
folder (``$CUECAST_MATERIAL_CACHE``, default ``~/.cache/cuecast/debian``), where
``apt-get download`` and ``dpkg-deb -x`` put them without installing anything (apt's
package lists are refreshed first when root and they are missing).
``MaterialUnavailable`` says what to run when neither works. Only the benches fetch;
tests that need recorded material use the short excerpts shipped in
``samples/recorded/`` (see its README for source and licence).
"""

from __future__ import annotations

import fcntl
import gzip
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np


class MaterialUnavailable(RuntimeError):
    """A Debian package with recorded material could not be found nor fetched."""


@dataclass(frozen=True)
class Source:
    name: str
    kind: str               # "speech" or "music"
    packages: tuple[str, ...]
    licence: str
    folder: str             # where the package puts the files, below its root
    pattern: str            # file names, a glob below folder
    description: str


SOURCES: dict[str, Source] = {s.name: s for s in (
    Source("asterisk", "speech", ("asterisk-core-sounds-fr-g722", "asterisk-core-sounds-fr"),
           "CC-BY-SA-3.0", "usr/share/asterisk/sounds/fr_CA_f_June", "**/*.g722",
           "Canadian-French prompts, one female voice, 16 kHz G.722, with their texts"),
    Source("ktuberling", "speech", ("ktuberling-data",), "GPL-2+",
           "usr/share/ktuberling/sounds/fr", "*.wav",
           "French words of KTuberling, one voice, 8 kHz"),
    Source("wesnoth", "music", ("wesnoth-1.16-music",), "GPL-2+",
           "usr/share/games/wesnoth/1.16/data/core/music", "*.ogg",
           "orchestral game music"),
    Source("singularity", "music", ("singularity-music",), "CC-BY-SA-3.0",
           "usr/share/games/singularity/music", "**/*.ogg",
           "electronic and ambient game music"),
)}

ASTERISK_TEXTS = "usr/share/doc/asterisk-core-sounds-fr/core-sounds-fr.txt.gz"


@dataclass(frozen=True)
class Utterance:
    """One recorded utterance and what it says."""
    source: str
    name: str               # e.g. "agent-pass", "dictate/pause", "egypte_chameau"
    path: Path
    text: str


def cache_dir() -> Path:
    return Path(os.environ.get("CUECAST_MATERIAL_CACHE") or Path.home() / ".cache" / "cuecast" / "debian")


def _installed(package: str) -> bool:
    return Path(f"/var/lib/dpkg/info/{package}.list").exists()


def _fetch(package: str, into: Path) -> None:
    """apt-get download ``package`` and unpack it into ``into`` (no installation)."""
    if not shutil.which("apt-get") or not shutil.which("dpkg-deb"):
        raise MaterialUnavailable(f"{package}: no apt-get/dpkg-deb here; install the Debian package "
                                  f"{package} on a Debian machine, or set CUECAST_MATERIAL_CACHE to a "
                                  f"folder where it is unpacked")
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(["apt-get", "download", package], cwd=tmp, capture_output=True, text=True)
        if r.returncode != 0 and os.geteuid() == 0:
            subprocess.run(["apt-get", "update", "-q"], capture_output=True)
            r = subprocess.run(["apt-get", "download", package], cwd=tmp, capture_output=True, text=True)
        debs = list(Path(tmp).glob("*.deb"))
        if r.returncode != 0 or not debs:
            last = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["no .deb downloaded"]
            raise MaterialUnavailable(f"{package}: apt-get download failed ({last[0]}); run "
                                      f"'apt-get update' as root, or 'apt-get install {package}'")
        part = into.with_name(into.name + ".part")
        shutil.rmtree(part, ignore_errors=True)
        subprocess.run(["dpkg-deb", "-x", str(debs[0]), str(part)], check=True, capture_output=True)
        part.rename(into)


def package_root(package: str) -> Path:
    """The root under which ``package``'s files are: / if installed, else its unpacked copy."""
    if _installed(package):
        return Path("/")
    cache = cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    into = cache / package
    with open(cache / f"{package}.lock", "w") as lock:      # several benches may ask at once
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not into.is_dir():
            _fetch(package, into)
    return into


def files(source: str) -> list[Path]:
    """Every file of ``source`` (sorted; fetched when missing)."""
    s = SOURCES[source]
    folder = package_root(s.packages[0]) / s.folder
    found = sorted(folder.glob(s.pattern))
    if not found:
        raise MaterialUnavailable(f"{source}: no {s.pattern} under {folder}")
    return found


_NON_SPEECH = re.compile(r"^\s*[\[(].*[\])]\s*$")
_REMARK = re.compile(r"\s*\([^)]*\)")


def _asterisk_texts() -> dict[str, str]:
    path = package_root("asterisk-core-sounds-fr") / ASTERISK_TEXTS
    texts = {}
    with gzip.open(path, "rt", encoding="utf-8") as f:
        for line in f:
            if line.startswith(";") or ":" not in line:
                continue
            name, text = (p.strip() for p in line.split(":", 1))
            if text and not _NON_SPEECH.match(text):
                text = _REMARK.sub("", text).strip()
                if re.search(r"[A-Za-zÀ-ÿ]", text):
                    texts[name] = text
    return texts


#: KTuberling's file names without their accents and apostrophes, restored (the rest read as written)
KTUBERLING_WORDS = {
    "ane": "âne", "barriere": "barrière", "baton": "bâton", "boule-de-noel": "boule de Noël",
    "camion-de-depannage": "camion de dépannage", "chandelles-allumees": "chandelles allumées",
    "cle": "clé", "cloture": "clôture", "coeur": "cœur", "comete": "comète", "echelle": "échelle",
    "ecole": "école", "elephant": "éléphant", "etoile": "étoile", "etoile-filante": "étoile filante",
    "fleche": "flèche", "fleches": "flèches", "fumee": "fumée", "fusee": "fusée", "garcon": "garçon",
    "hotel": "hôtel", "j-ai-une-idee": "j'ai une idée", "j-aime": "j'aime", "j-examine": "j'examine",
    "je-me-fache": "je me fâche", "mecanicien": "mécanicien", "noeud-papillon": "nœud papillon",
    "oeil": "œil", "pecheur": "pêcheur", "planete": "planète", "tete": "tête",
    "boucle-d-oreille": "boucle d'oreille", "Tux-l-enfant": "Tux l'enfant",
    "Tux-la-sorciere": "Tux la sorcière", "Tux-le-frere": "Tux le frère", "Tux-le-sheriff": "Tux le shérif",
    "avis-recherche": "avis de recherche", "tracteur-routier": "tracteur routier",
    "benne-basculante": "benne basculante", "pigeon-volant": "pigeon volant",
}


def _ktuberling_text(stem: str) -> str:
    word = stem.split("_", 1)[1] if "_" in stem else stem      # "egypte_chameau": the theme first
    return KTUBERLING_WORDS.get(word, word.replace("-", " "))


@lru_cache(maxsize=None)
def speech(source: str) -> tuple[Utterance, ...]:
    """The utterances of a speech source with their texts (those without a text are left out)."""
    s = SOURCES[source]
    if s.kind != "speech":
        raise ValueError(f"{source} is {s.kind}, not speech")
    out = []
    if source == "asterisk":
        texts = _asterisk_texts()
        folder = package_root(s.packages[0]) / s.folder
        for p in files(source):
            name = p.relative_to(folder).with_suffix("").as_posix()
            if name in texts:
                out.append(Utterance(source, name, p, texts[name]))
    else:
        for p in files(source):
            out.append(Utterance(source, p.stem, p, _ktuberling_text(p.stem)))
    return tuple(out)


def music(source: str) -> list[Path]:
    """The pieces of a music source."""
    if SOURCES[source].kind != "music":
        raise ValueError(f"{source} is {SOURCES[source].kind}, not music")
    return files(source)


def load(path: str | os.PathLike, sample_rate: int = 48000, channels: int | None = None,
         start_ms: int = 0, duration_ms: int | None = None) -> np.ndarray:
    """Samples of a recorded file as float32 (n, channels) at ``sample_rate``, decoded by ffmpeg."""
    from codec.mediaread import read_audio
    return read_audio(path, sample_rate=sample_rate, channels=channels,
                      start_ms=start_ms, duration_ms=duration_ms).samples


def licence_note(source: str) -> str:
    """One line to put beside anything made from ``source``: what it is, from where, under what."""
    s = SOURCES[source]
    return f"{s.description}; Debian package {s.packages[0]}; licence {s.licence}"


#: the short excerpts shipped with the source (samples/recorded/README.md: sources, licences)
EXCERPTS = Path(__file__).resolve().parents[2] / "samples" / "recorded"


def shipped_speech() -> tuple[Utterance, ...]:
    """The shipped Asterisk prompts with their texts (no download; a source checkout only)."""
    rows = (EXCERPTS / "asterisk_fr.tsv").read_text(encoding="utf-8").splitlines()[1:]
    return tuple(Utterance("asterisk", name, EXCERPTS / file, text)
                 for file, name, text in (r.split("\t") for r in rows if r.strip()))


def shipped_music() -> dict[str, Path]:
    """The shipped music excerpts by name: "sparse-orchestral", "dense-orchestral", "tonal-pads"."""
    return {"sparse-orchestral": EXCERPTS / "wesnoth_sad_0-20s.ogg",
            "dense-orchestral": EXCERPTS / "wesnoth_frantic_30-50s.ogg",
            "tonal-pads": EXCERPTS / "singularity_orbital-elevator_60-80s.ogg"}
