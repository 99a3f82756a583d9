"""`python -m lab.testclip [-o DIR]`: the neural-voice clip `make test` aligns
(``tests/encoder/data/kokoro_clip.*``).

16 s of Kokoro-82M (``cuecast.material.voices``, two of its voices) over the music bed at 12 dB,
subtitles shifted by up to +-400 ms, one cue holding two sentences of two speakers; written as
16 kHz FLAC with its subtitles (SRT) and its truth (JSON: each phoneme's onset from the model's
durations). Deterministic but for onnxruntime's arithmetic; the files in the repository are the
ones the test expects.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys


def main(argv: list[str] | None = None) -> int:
    here = pathlib.Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser(prog="python -m lab.testclip", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-o", "--output", default=str(here / "tests" / "encoder" / "data"))
    a = ap.parse_args(argv)
    import numpy as np
    import soundfile as sf

    from cuecast.material import timed, voices
    from encoder import speech

    class Two(voices.Kokoro):
        VOICES = ("jm_kumo", "jf_alpha")
    sents = ["Le train pour Lyon partira avec vingt minutes de retard.", "Il pleuvra demain sur toute la moitié nord du pays.",
             "Mon frère habite à Marseille depuis bientôt dix ans.", "Voici les résultats du tirage de ce soir."]
    for seed in range(40):
        P = timed.make_programme(seed, 16, bed="music", snr_db=12.0, merge_prob=0.6, sentences=sents,
                                 source=Two(), sr=16000)
        if any(len(c.utterances) > 1 and len({P.utterances[u].voice for u in c.utterances}) > 1 for c in P.cues) \
                and len(P.cues) >= 2 and len({u.text for u in P.utterances}) == len(P.utterances):
            break
    out = pathlib.Path(a.output)
    out.mkdir(parents=True, exist_ok=True)
    sf.write(out / "kokoro_clip.flac", np.clip(P.samples, -1, 1), P.sample_rate, subtype="PCM_16")
    (out / "kokoro_clip.srt").write_text(P.srt(), encoding="utf-8")
    truth = {"seed": seed, "source": "kokoro (jm_kumo, jf_alpha)", "bed": "music 12 dB",
             "utterances": [{"text": u.text, "voice": u.voice, "phonemes": u.phonemes} for u in P.utterances],
             "cues": [{"index": c.index, "utterances": c.utterances} for c in P.cues]}
    (out / "kokoro_clip.json").write_text(json.dumps(truth, ensure_ascii=False, indent=0), encoding="utf-8")
    del speech
    print(f"{out}/kokoro_clip.{{flac,srt,json}}: seed {seed}, {len(P.cues)} cues, {len(P.utterances)} utterances")
    return 0


if __name__ == "__main__":
    sys.exit(main())
