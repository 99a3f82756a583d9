"""Speech programmes with known phoneme times: the timing bench's material, and its tests'.

French speech synthesized with espeak-ng through ``encoder.speech`` with voices and rates
other than the aligner's (``encoder.align.REFERENCE_VOICE``), its phonemes' true times
taken from the synthesis events of that voice; utterances separated by gaps, mixed at
48 kHz over a music-like bed (chords, bass, drums) or a noise bed at a speech-to-bed
ratio drawn per programme; subtitles derived from it with start and end shifted by up to
+-400 ms, consecutive utterances merged into one cue, and (``condense``) words dropped
from the subtitle text. ``vary`` goes further from what the test voices share with the
aligner's references: piecewise tempo warps of 0.8-1.25x, spectral tilt, a synthetic room.

``onset_errors`` and ``score_programme`` measure the encoder's timing against that truth.
"""

from __future__ import annotations

import difflib
import pathlib
from dataclasses import dataclass, field

import numpy as np

from cuecast.material.programmes import srt_time
from codec.score import DEFAULT_TIMING

SR = 48000
LOOP_S = 47

SENTENCES = [
    "Bonjour à tous, et bienvenue dans notre journal du soir.",
    "Le gouvernement a présenté ce matin son nouveau projet de loi.",
    "Il pleuvra demain sur toute la moitié nord du pays.",
    "Les enfants jouent dans le jardin depuis le début de l'après-midi.",
    "Je ne sais pas si tu as raison, mais je te fais confiance.",
    "Nous partirons à la montagne au mois de février.",
    "Le train pour Lyon partira avec vingt minutes de retard.",
    "Elle a toujours voulu devenir médecin, comme sa grand-mère.",
    "Qu'est-ce que tu veux manger ce soir ?",
    "La mairie a décidé de fermer la piscine pendant l'été.",
    "Mon frère habite à Marseille depuis bientôt dix ans.",
    "Attention, la route est glissante après le virage !",
    "Les chercheurs ont découvert une nouvelle espèce de papillon.",
    "On se retrouve devant le cinéma à huit heures ?",
    "Le musée du Louvre accueille chaque année des millions de visiteurs.",
    "Il faut absolument que je termine ce travail avant lundi.",
    "Les agriculteurs manifestent contre la baisse des prix du lait.",
    "Tu peux fermer la fenêtre, s'il te plaît ?",
    "Le match s'est terminé par une victoire de l'équipe locale.",
    "Personne ne s'attendait à une telle nouvelle.",
    "Le boulanger ouvre sa boutique tous les jours à six heures.",
    "Ils ont acheté une vieille maison au bord de la mer.",
    "La conférence reprendra après une courte pause.",
    "Je t'avais pourtant dit de ne pas toucher à ce bouton.",
    "Le président recevra ses homologues européens jeudi prochain.",
    "Nous avons marché pendant des heures sans croiser personne.",
    "Ce film raconte l'histoire d'un jeune garçon perdu dans la forêt.",
    "Les prix de l'énergie ont encore augmenté ce mois-ci.",
    "Vous trouverez toutes les informations sur notre site.",
    "Mais enfin, qu'est-ce qui se passe ici ?",
    "Le chat dort sur le canapé du salon.",
    "Une tempête violente a frappé les côtes bretonnes cette nuit.",
    "Il est arrivé en retard, comme d'habitude.",
    "Les élèves passeront leurs examens au début du mois de juin.",
    "Elle chante dans une chorale depuis qu'elle est toute petite.",
    "Voici les résultats du tirage de ce soir.",
]

#: voices of the test speech: none is the aligner's reference voice
TEST_VOICES = ["fr+f2", "fr+f4", "fr-be+m3", "fr-ch+f1", "fr+m5", "fr-be+f3", "fr-ch+m7", "fr+m2",
               "fr-be+f5", "fr+m6"]
RATES = (125, 215)
PITCHES = (25, 75)


@dataclass
class Utterance:
    text: str
    voice: str
    rate: int
    start_ms: int
    end_ms: int
    #: (chart symbol, start_ms, end_ms), absolute programme time, pauses left out
    phonemes: list[tuple[str, int, int]]


@dataclass
class Cue:
    index: int
    start_ms: int
    end_ms: int
    text: str
    utterances: list[int]


@dataclass
class Programme:
    samples: np.ndarray
    sample_rate: int
    utterances: list[Utterance]
    cues: list[Cue]
    bed: str
    snr_db: float
    info: dict = field(default_factory=dict)

    def srt(self) -> str:
        return "".join(f"{c.index}\n{srt_time(c.start_ms)} --> {srt_time(c.end_ms)}\n{c.text}\n\n"
                       for c in self.cues)

    def truth(self) -> list[tuple[str, int, int]]:
        return [p for u in self.utterances for p in u.phonemes]


# --- beds ------------------------------------------------------------------

def music_bed(n: int, rng: np.random.Generator, sr: int = SR) -> np.ndarray:
    """Music-like: chords of harmonic notes, a bass line, kick and hi-hat, at 100-130 bpm.

    Longer than ``LOOP_S`` it is a loop of that length repeated (long programmes).
    """
    if n > LOOP_S * sr:
        loop = music_bed(LOOP_S * sr, rng, sr)
        return np.tile(loop, n // len(loop) + 1)[:n]
    t_beat = 60.0 / rng.uniform(100, 130)
    beat = int(t_beat * sr)
    out = np.zeros(n + 4 * beat, np.float32)
    roots = [0, 5, 7, 9, 3, 10]
    pos, k = 0, 0
    tt = np.arange(4 * beat) / sr
    while pos < n:
        root = 110 * 2 ** (roots[k % len(roots)] / 12 + rng.integers(0, 2))
        chord = [root * 2 ** (iv / 12) for iv in (0, 4, 7, 12)]
        env = np.exp(-tt / rng.uniform(0.6, 1.6)).astype(np.float32)
        seg = np.zeros(len(tt), np.float32)
        for f in chord:
            for h in range(1, 7):  # a bright timbre: energy across the speech band
                if f * h < sr / 2:
                    seg += (0.5 / h) * np.sin(2 * np.pi * f * h * tt + rng.uniform(0, 6.28)).astype(np.float32)
        out[pos:pos + len(tt)] += 0.15 * seg * env
        for b in range(4):
            p = pos + b * beat
            ln = min(beat, len(out) - p)
            tb = np.arange(ln) / sr
            bass = np.sin(2 * np.pi * root / 2 * tb) * np.exp(-tb / 0.3)
            kick = np.sin(2 * np.pi * (50 + 80 * np.exp(-tb / 0.03)) * tb) * np.exp(-tb / 0.12)
            out[p:p + ln] += (0.25 * bass + 0.5 * kick * (b % 2 == 0)).astype(np.float32)
            for half in (0, beat // 2):  # hi-hat: short bursts of high-passed noise
                q = p + half
                hl = min(int(0.05 * sr), len(out) - q)
                if hl > 0:
                    hh = np.diff(rng.standard_normal(hl + 1)).astype(np.float32)
                    out[q:q + hl] += 0.08 * hh * np.exp(-np.arange(hl) / (0.015 * sr))
        pos += 4 * beat
        k += 1
    return out[:n]


def noise_bed(n: int, rng: np.random.Generator, sr: int = SR) -> np.ndarray:
    """Pink noise (Kellet's filter) with a slow level wander (street, air conditioning, crowd)."""
    from scipy.signal import lfilter
    w = rng.standard_normal(n).astype(np.float32)
    x = lfilter([0.049922035, -0.095993537, 0.050612699, -0.004408786],
                [1, -2.494956002, 2.017265875, -0.522189400], w).astype(np.float32)
    wander = 1 + 0.4 * np.sin(2 * np.pi * np.arange(n) / (sr * rng.uniform(3, 9)) + rng.uniform(0, 6))
    return x * wander.astype(np.float32)


# --- what makes the test speech unlike espeak's ----------------------------------

def tempo_warp(x: np.ndarray, rng: np.random.Generator):
    """Piecewise tempo change (0.8-1.25x over 250-700 ms pieces); returns y and the input->output map."""
    n = len(x)
    bounds = [0]
    while bounds[-1] < n:
        bounds.append(min(n, bounds[-1] + int(rng.uniform(0.25, 0.7) * SR)))
    b = np.asarray(bounds, np.float64)
    rates = rng.uniform(0.8, 1.25, len(b) - 1)
    ob = np.concatenate([[0.0], np.cumsum(np.diff(b) / rates)])
    t_in = np.interp(np.arange(int(ob[-1])), ob, b)
    y = np.interp(t_in, np.arange(n), x).astype(np.float32)

    def fwd(s: float) -> float:
        return float(np.interp(s, b, ob))
    return y, fwd


def tilt(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A first-order spectral tilt: from dull (low-pass) to bright (pre-emphasis)."""
    from scipy.signal import lfilter
    a = rng.uniform(-0.6, 0.7)
    y = lfilter([1.0, -a], [1.0], x) if a > 0 else lfilter([1.0 + a], [1.0, a], x)
    return (y * np.sqrt(np.mean(x ** 2) / (np.mean(y ** 2) + 1e-12))).astype(np.float32)


def room(x: np.ndarray, rng: np.random.Generator, sr: int) -> np.ndarray:
    """A synthetic room: direct sound, then an exponentially decaying noise tail."""
    from scipy.signal import fftconvolve
    rt60 = rng.uniform(0.3, 0.7)
    t = np.arange(int(rt60 * sr)) / sr
    h = rng.standard_normal(len(t)) * np.exp(-6.9 * t / rt60)
    h[: int(0.003 * sr)] = 0
    h *= 0.5 / np.sqrt(np.sum(h ** 2))  # direct-to-reverberant about +6 dB
    h[0] = 1.0
    return fftconvolve(x, h)[: len(x)].astype(np.float32)


# --- programmes --------------------------------------------------------------

def make_programme(seed: int, duration_s: float = 30, bed: str = "music", snr_db: float | None = None,
                   shift_ms: int = 400, merge_prob: float = 0.3, condense_prob: float = 0.0,
                   sentences: list[str] | None = None, sr: int = SR, vary: bool = False,
                   source=None) -> Programme:
    """A programme with ground truth (see the module doc).

    ``vary``: break what the test voices share with the aligner's espeak-ng
    references -- each utterance's tempo is warped piecewise (250-700 ms
    pieces at 0.8-1.25x, the truth warped with it), its spectrum tilted, and
    the speech track goes through a synthetic room (reverberation time
    0.3-0.7 s).

    ``source``: a ``cuecast.material.voices.Source`` (another voice source: other espeak-ng
    variants, a neural TTS, recorded speech) instead of the default espeak-ng ``TEST_VOICES``.
    """
    from encoder import speech
    SR = sr  # noqa: N806 -- the whole programme at this rate
    rng = np.random.default_rng(seed)
    sents = sentences or SENTENCES
    n_total = int(duration_s * SR)
    speech_track = np.zeros(n_total, np.float32)
    utts: list[Utterance] = []
    pos = int(rng.uniform(0.5, 1.5) * SR)
    while True:
        if source is None:
            text = sents[int(rng.integers(len(sents)))]
            voice = TEST_VOICES[int(rng.integers(len(TEST_VOICES)))]
            rate = int(rng.integers(*RATES))
            pitch = int(rng.integers(*PITCHES))
            sp = speech.synthesize(text, voice=voice, rate=rate, pitch=pitch, sample_rate=SR)
            samples, ph = sp.samples, sp.spoken()
        else:
            text, samples, ph, voice = _from_source(source, sentences, rng, SR)
            rate = 0
        if not ph:
            continue
        timed = [p for p in ph if p[1] >= 0]
        a0, b0 = timed[0][1], timed[-1][2]
        if source is not None:  # keep the breath before and the decay after (they are the voice's)
            a0 = max(0, a0 - SR // 20) if ph[0][1] >= 0 else 0
            b0 = min(len(samples), b0 + SR // 8) if ph[-1][1] >= 0 else len(samples)
        x = samples[a0:b0]
        fwd = None
        if vary:
            x, fwd = tempo_warp(x, rng)
            x = tilt(x, rng)
        if pos + len(x) > n_total - SR // 2:
            break
        gain = 10 ** (rng.uniform(-4, 2) / 20)  # speakers' levels vary
        speech_track[pos:pos + len(x)] += gain * x
        if fwd is not None:
            ph = [(s, int(fwd(a - a0)) + a0, int(fwd(b - a0)) + a0) if a >= 0 else (s, a, b) for s, a, b in ph]
        phon = [(s, (pos + a - a0) * 1000 // SR, (pos + b - a0) * 1000 // SR) if a >= 0 else (s, -1, -1)
                for s, a, b in ph]
        timed = [p for p in phon if p[1] >= 0]
        utts.append(Utterance(text, voice, rate, timed[0][1], timed[-1][2], phon))
        pos += len(x) + int(rng.uniform(0.3, 2.5) * SR)
    if vary:
        speech_track = room(speech_track, rng, SR)
    # mix: speech at about -23 dBFS while active, the bed below it by snr_db
    active = np.concatenate([speech_track[u.start_ms * SR // 1000:u.end_ms * SR // 1000] for u in utts]) \
        if utts else speech_track
    rms_s = float(np.sqrt(np.mean(active.astype(np.float64) ** 2)) + 1e-9)
    speech_track *= (10 ** (-23 / 20)) / rms_s
    if snr_db is None:
        snr_db = float(rng.uniform(6, 18)) if bed == "music" else float(rng.uniform(8, 22))
    if bed == "none":
        mix = speech_track
    else:
        b = music_bed(n_total, rng, SR) if bed == "music" else noise_bed(n_total, rng, SR)
        rb = float(np.sqrt(np.mean(b.astype(np.float64) ** 2)) + 1e-9)
        mix = speech_track + b * ((10 ** (-23 / 20)) / rb / 10 ** (snr_db / 20))
    mix = np.clip(mix, -1, 1).astype(np.float32)
    cues = make_cues(utts, rng, shift_ms, merge_prob, condense_prob, n_total * 1000 // SR)
    return Programme(mix, SR, utts, cues, bed, snr_db,
                     {"seed": seed, "shift_ms": shift_ms, "merge_prob": merge_prob, "condense_prob": condense_prob})


def _from_source(source, sentences, rng: np.random.Generator, sr: int):
    """One utterance of ``source`` at ``sr``: (text, samples, phonemes in samples, voice)."""
    from encoder import speech
    texts = sentences or (source.sentences() if hasattr(source, "sentences") else SENTENCES)
    text = texts[int(rng.integers(len(texts)))]
    sp = source.speak(text, rng)
    x = speech.resample(sp.samples, sp.sample_rate, sr)
    r = sr / sp.sample_rate
    ph = [(s, int(round(a * r)), int(round(b * r))) if a >= 0 else (s, -1, -1) for s, a, b in sp.phonemes]
    return sp.text or text, x, ph, sp.voice


def make_cues(utts: list[Utterance], rng: np.random.Generator, shift_ms: int, merge_prob: float,
              condense_prob: float, total_ms: int) -> list[Cue]:
    cues: list[Cue] = []
    i = 0
    while i < len(utts):
        idx = [i]
        if i + 1 < len(utts) and rng.random() < merge_prob:
            idx.append(i + 1)
        text = " ".join(utts[j].text for j in idx)
        if condense_prob and rng.random() < condense_prob:
            words = text.split()
            if len(words) > 4:
                k = int(rng.integers(1, len(words) - 2))
                del words[k]
                text = " ".join(words)
        a = utts[idx[0]].start_ms + int(rng.integers(-shift_ms, shift_ms + 1))
        b = utts[idx[-1]].end_ms + int(rng.integers(-shift_ms, shift_ms + 1))
        a = max(0, a, cues[-1].end_ms + 40 if cues else 0)
        b = min(total_ms, max(b, a + 500))
        cues.append(Cue(len(cues) + 1, a, b, text, idx))
        i = idx[-1] + 1
    return cues


# --- measurement -------------------------------------------------------------

def matched(truth: list[tuple[str, int, int]], got: list[tuple[str, int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Indices (into truth, into got) of the phonemes matched by symbol sequence whose truth is timed."""
    sm = difflib.SequenceMatcher(None, [t[0] for t in truth], [g[0] for g in got], autojunk=False)
    ti, gi = [], []
    for blk in sm.get_matching_blocks():
        for k in range(blk.size):
            if truth[blk.a + k][1] >= 0:  # -1: said, not timed (recorded speech labelled in part)
                ti.append(blk.a + k)
                gi.append(blk.b + k)
    return np.asarray(ti, np.int64), np.asarray(gi, np.int64)


def onset_errors(truth: list[tuple[str, int, int]], got: list[tuple[str, int, int]]) -> np.ndarray:
    """|onset error| (ms) of the phonemes of ``got`` matched to ``truth`` by symbol sequence."""
    ti, gi = matched(truth, got)
    return np.asarray([abs(got[g][1] - truth[t][1]) for t, g in zip(ti, gi)], dtype=np.int64)


@dataclass
class CueError:
    """How far one cue's phonemes are from the truth, and how it was timed."""
    index: int
    utterances: int     # sentences in the cue
    speakers: int       # distinct voices in the cue
    aligned_on_audio: bool
    confidence: float | None
    phonemes: int       # timed truth phonemes matched
    median_ms: float | None
    errors: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, np.int64))


def cue_errors(P: Programme, score) -> list[CueError]:
    """Per cue of ``P``: its phonemes' onset errors in ``score`` and how the score timed it."""
    truth = P.truth()
    got = [(p.symbol, p.start_ms, p.end_ms) for p in score.phonemes]
    ti, gi = matched(truth, got)
    owner = np.concatenate([[k] * len(u.phonemes) for k, u in enumerate(P.utterances)]).astype(np.int64) \
        if P.utterances else np.zeros(0, np.int64)
    cue_of_utt = {u: c for c, cue in enumerate(P.cues) for u in cue.utterances}
    err = np.asarray([abs(got[g][1] - truth[t][1]) for t, g in zip(ti, gi)], np.int64)
    cue_idx = np.asarray([cue_of_utt[int(owner[t])] for t in ti], np.int64)
    out = []
    for c, cue in enumerate(P.cues):
        e = err[cue_idx == c]
        info = score.cues[c] if c < len(score.cues) else None
        conf = getattr(info, "confidence", None) if info is not None else None
        out.append(CueError(cue.index, len(cue.utterances), len({P.utterances[u].voice for u in cue.utterances}),
                            info is not None and info.alignment == "audio", conf, int(len(e)),
                            float(np.median(e)) if len(e) else None, e))
    return out


def score_programme(P: Programme, srt_dir: pathlib.Path, name: str, audio: bool = True,
                    vad_backend: str | None = None, timing: str = DEFAULT_TIMING, aligner: str | None = None):
    """The real stage on a programme: front end on its SRT, then timing (with or without audio)."""
    from encoder import frontend
    from encoder import timing as etiming
    path = srt_dir / f"{name}.srt"
    path.write_text(P.srt(), encoding="utf-8")
    an = frontend.analyze_subtitles(str(path))
    if audio:
        return etiming.score_analysis(an, P.samples, P.sample_rate, timing, vad_backend, aligner=aligner)
    return etiming.score_analysis(an, None, None, timing)
