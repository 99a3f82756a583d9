"""Recorded pieces for the audio carrier's corpus: speech and music cuecast did not make.

From Debian packages (``cuecast.material.recorded``: licences there and in samples/recorded/README.md):

    rec-june         Asterisk's French prompts (one professional voice, "June", 16 kHz G.722)
                     read one after another with pauses: a solo voice as recorded, its own noise floor
    rec-june-pads    the same voice 12 dB over Singularity's ambient pads (electronic, tonal)
    rec-june-orch    over a sparse orchestral piece of Wesnoth ("sad")
    rec-june-dense   over a dense orchestral piece of Wesnoth ("frantic")

each at -23 and -31 LUFS, 40 s, 48 kHz stereo, with the prompts' own texts as subtitles (one cue a
prompt). ``recorded_music()`` gives the music alone, for the false-frame test. Fetched when missing
(``apt-get download``, nothing installed); where that cannot be done the pieces are skipped, saying so.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from cuecast.material.carrier_corpus import SR, Cue, Piece

BEDS = {"pads": ("singularity", "orbital"), "orch": ("wesnoth", "sad"), "dense": ("wesnoth", "frantic")}


def _music(source: str, name_part: str, n: int, offset_s: float = 20.0) -> np.ndarray:
    from cuecast.material import recorded
    path = next(p for p in recorded.music(source) if name_part in p.name.lower())
    x = recorded.load(path, SR, channels=2, start_ms=int(offset_s * 1000)).astype(np.float64)
    while len(x) < n:
        x = np.concatenate([x, x])
    return x[:n]


def _voice(n: int, rng) -> tuple[np.ndarray, list[tuple[int, int]], list[Cue]]:
    from cuecast.material import recorded
    utts = [u for u in recorded.speech("asterisk") if 3 <= len(u.text.split()) <= 25]
    y = np.zeros(n)
    spans, cues = [], []
    at = int(1.5 * SR)
    for i in rng.permutation(len(utts)):
        u = utts[int(i)]
        x = recorded.load(u.path, SR, channels=1)[:, 0].astype(np.float64)
        env = np.convolve(np.abs(x), np.ones(480) / 480, "same")
        live = np.flatnonzero(env > env.max() * 10 ** (-35 / 20))           # the prompt, not its silences
        if len(live) == 0:
            continue
        x = x[max(0, live[0] - 2400):live[-1] + 2400]
        if at + len(x) > n - SR // 2:
            break
        y[at:at + len(x)] += x / (np.sqrt(np.mean(x ** 2)) + 1e-9) * 0.1
        spans.append((at + 2400, at + len(x) - 2400))
        cues.append(Cue(at * 1000 // SR, (at + len(x)) * 1000 // SR, u.text))
        at += len(x) + int(rng.uniform(0.3, 1.0) * SR)
    return y, spans, cues


def recorded_pieces(cache: pathlib.Path, seconds: float = 40.0) -> list[Piece]:
    """The recorded pieces (cached as WAV + JSON in ``cache``); [] with a note when unavailable."""
    import soundfile as sf
    from cuecast.material import recorded
    from cuecast.material.music import to_loudness
    out = []
    try:
        n = int(seconds * SR)
        voice = None
        for kind in ("june", "june-pads", "june-orch", "june-dense"):
            for lv in (-23.0, -31.0):
                name = f"rec-{kind}{int(lv)}"
                wav, meta = cache / f"{name}.wav", cache / f"{name}.json"
                if not (wav.exists() and meta.exists()):
                    if voice is None:
                        voice = _voice(n, np.random.default_rng(1919))
                    sp, spans, cues = voice
                    x = to_loudness(np.stack([sp, sp], axis=1), SR, -23.0)
                    bed = kind.split("-")[1] if "-" in kind else None
                    if bed:
                        src, part = BEDS[bed]
                        x = x + to_loudness(_music(src, part, n), SR, -23.0) * 10 ** (-12 / 20)
                    y = to_loudness(x, SR, lv)
                    sf.write(wav, y, SR, subtype="FLOAT")
                    meta.write_text(json.dumps({"speech_spans": spans, "cues": [c.__dict__ for c in cues],
                                                "source": recorded.licence_note("asterisk")
                                                + ("; " + recorded.licence_note(BEDS[bed][0]) if bed else "")}))
                y, _ = sf.read(wav, dtype="float64", always_2d=True)
                j = json.loads(meta.read_text())
                out.append(Piece(name, f"rec-{kind}", lv, y, [tuple(s) for s in j["speech_spans"]],
                                 [Cue(**c) for c in j["cues"]], "recorded", j["source"]))
    except (recorded.MaterialUnavailable, StopIteration, OSError) as e:
        print(f"  recorded pieces skipped: {e}", flush=True)
    return out


def recorded_music(seconds_each: float = 60.0) -> list[tuple[str, np.ndarray]]:
    """Every piece of the two music sources (up to ``seconds_each``), unmarked, stereo at SR."""
    from cuecast.material import recorded
    out = []
    for source in ("wesnoth", "singularity"):
        try:
            paths = recorded.music(source)
        except recorded.MaterialUnavailable as e:
            print(f"  {source} skipped: {e}", flush=True)
            continue
        for p in paths:
            x = recorded.load(p, SR, channels=2, duration_ms=int(seconds_each * 1000)).astype(np.float64)
            out.append((f"{source}/{p.stem}", x))
    return out
