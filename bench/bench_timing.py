"""Timing benchmark: phoneme-onset error of the audio aligner and of the duration model,
voice activity detectors compared, and the speed of scoring a 90-minute programme.

Test material (``make_programme``): French speech synthesized with espeak-ng
through ``encoder.speech`` with voices and rates other than the aligner's
(``encoder.align.REFERENCE_VOICE``), its phonemes' true times taken from the
synthesis events of that voice; utterances separated by gaps, mixed at 48 kHz
over a music-like bed (chords, bass, drums) or a noise bed at a
speech-to-bed ratio drawn per programme; subtitles derived from it with
start and end shifted by up to +-400 ms, consecutive utterances merged into
one cue, and (``condense``) words dropped from the subtitle text.
Two conditions go further from what the test voices share with the
aligner's espeak-ng references: ``varied+room`` (piecewise tempo warps of
0.8-1.25x, spectral tilt, a synthetic room) and ``AAC 96k`` (the mix through
AAC at 96 kb/s and back, read as ``cuecast score --media`` reads it).

The unit tests reuse ``make_programme`` on short programmes.

Writes under ``results_dir``: ``timing.md``, ``timing.csv``, ``timing.json``,
``timing_errors.png``, ``vad.md``, ``vad.csv``.
"""

from __future__ import annotations

import difflib
import json
import pathlib
import time
from dataclasses import dataclass, field

import numpy as np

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
        return "".join(f"{c.index}\n{_srt_time(c.start_ms)} --> {_srt_time(c.end_ms)}\n{c.text}\n\n"
                       for c in self.cues)

    def truth(self) -> list[tuple[str, int, int]]:
        return [p for u in self.utterances for p in u.phonemes]


def _srt_time(ms: int) -> str:
    h, ms = divmod(ms, 3_600_000)
    m, ms = divmod(ms, 60_000)
    s, ms = divmod(ms, 1000)
    return f"{h:02d}:{m:02d}:{s:02d},{ms:03d}"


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
                   sentences: list[str] | None = None, sr: int = SR, vary: bool = False) -> Programme:
    """A programme with ground truth (see the module doc).

    ``vary``: break what the test voices share with the aligner's espeak-ng
    references -- each utterance's tempo is warped piecewise (250-700 ms
    pieces at 0.8-1.25x, the truth warped with it), its spectrum tilted, and
    the speech track goes through a synthetic room (reverberation time
    0.3-0.7 s).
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
        text = sents[int(rng.integers(len(sents)))]
        voice = TEST_VOICES[int(rng.integers(len(TEST_VOICES)))]
        rate = int(rng.integers(*RATES))
        pitch = int(rng.integers(*PITCHES))
        sp = speech.synthesize(text, voice=voice, rate=rate, pitch=pitch, sample_rate=SR)
        ph = sp.spoken()
        if not ph:
            continue
        a0 = ph[0][1]
        b0 = ph[-1][2]
        x = sp.samples[a0:b0]
        fwd = None
        if vary:
            x, fwd = tempo_warp(x, rng)
            x = tilt(x, rng)
        if pos + len(x) > n_total - SR // 2:
            break
        gain = 10 ** (rng.uniform(-4, 2) / 20)  # speakers' levels vary
        speech_track[pos:pos + len(x)] += gain * x
        if fwd is not None:
            ph = [(s, int(fwd(a - a0)) + a0, int(fwd(b - a0)) + a0) for s, a, b in ph]
        phon = [(s, (pos + a - a0) * 1000 // SR, (pos + b - a0) * 1000 // SR) for s, a, b in ph]
        utts.append(Utterance(text, voice, rate, phon[0][1], phon[-1][2], phon))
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

def onset_errors(truth: list[tuple[str, int, int]], got: list[tuple[str, int, int]]) -> np.ndarray:
    """|onset error| (ms) of the phonemes of ``got`` matched to ``truth`` by symbol sequence."""
    sm = difflib.SequenceMatcher(None, [t[0] for t in truth], [g[0] for g in got], autojunk=False)
    err = []
    for blk in sm.get_matching_blocks():
        for k in range(blk.size):
            err.append(abs(got[blk.b + k][1] - truth[blk.a + k][1]))
    return np.asarray(err, dtype=np.int64)


def score_programme(P: Programme, srt_dir: pathlib.Path, name: str, audio: bool = True,
                    vad_backend: str | None = None, timing: str = "gibert2005"):
    """The real stage on a programme: front end on its SRT, then timing (with or without audio)."""
    from encoder import frontend
    from encoder import timing as etiming
    path = srt_dir / f"{name}.srt"
    path.write_text(P.srt(), encoding="utf-8")
    an = frontend.analyze_subtitles(str(path))
    if audio:
        return etiming.score_analysis(an, P.samples, P.sample_rate, timing, vad_backend)
    return etiming.score_analysis(an, None, None, timing)


def _stats(e: np.ndarray) -> dict:
    if len(e) == 0:
        return {"n": 0, "median_ms": None, "p95_ms": None, "mean_ms": None, "within_50ms": None}
    return {"n": int(len(e)), "median_ms": round(float(np.median(e)), 1),
            "p95_ms": round(float(np.percentile(e, 95)), 1),
            "mean_ms": round(float(np.mean(e)), 1), "within_50ms": round(float(np.mean(e <= 50)), 3)}


CONDITIONS = [
    # name, bed, snr (None: drawn per programme), merge, condense, vary, AAC round trip, seeds
    ("music", "music", None, 0.3, 0.0, False, False, (101, 102, 103)),
    ("noise", "noise", None, 0.3, 0.0, False, False, (201, 202, 203)),
    ("clean", "none", None, 0.3, 0.0, False, False, (301,)),
    ("condensed", "music", None, 0.3, 0.6, False, False, (401, 402)),
    ("varied+room", "music", 10.0, 0.3, 0.0, True, False, (701, 702, 703)),
    ("AAC 96k", "music", None, 0.3, 0.0, False, True, (801, 802)),
    ("music 0 dB", "music", 0.0, 0.3, 0.0, False, False, (501, 502)),
    ("music 5 dB", "music", 5.0, 0.3, 0.0, False, False, (511, 512)),
    ("noise 5 dB", "noise", 5.0, 0.3, 0.0, False, False, (521, 522)),
]
#: the conditions pooled into the headline figure
POOLED = ("music", "noise", "clean", "condensed", "varied+room", "AAC 96k")
PROGRAMME_S = 60


def aac_round_trip(P: Programme, work: pathlib.Path) -> Programme:
    """The programme's audio through AAC at 96 kb/s stereo and back (16 kHz mono, as `--media` reads it)."""
    import soundfile as sf
    from codec.media import run_ffmpeg
    from encoder import timing as etiming
    wav, aac = work / "rt.wav", work / "rt.m4a"
    sf.write(wav, P.samples, P.sample_rate)
    run_ffmpeg(["-i", str(wav), "-ac", "2", "-c:a", "aac", "-b:a", "96k", str(aac)], "bench: AAC encode")
    x, sr = etiming.load_audio(str(aac))
    return Programme(x, sr, P.utterances, P.cues, P.bed, P.snr_db, dict(P.info, aac=True))


def accuracy(results_dir: pathlib.Path, work: pathlib.Path) -> tuple[list[dict], dict]:
    rows, pooled_a, pooled_d, hist = [], [], [], {}
    for name, bed, snr, merge, condense, vary, aac, seeds in CONDITIONS:
        ea_all, ed_all, n_cues, n_fb = [], [], 0, 0
        snrs = []
        for seed in seeds:
            P = make_programme(seed, PROGRAMME_S, bed=bed, snr_db=snr, merge_prob=merge,
                               condense_prob=condense, vary=vary)
            if aac:
                P = aac_round_trip(P, work)
            snrs.append(P.snr_db)
            sa, rep = score_programme(P, work, f"p{seed}")
            sd, _ = score_programme(P, work, f"p{seed}", audio=False)
            truth = P.truth()
            ea_all.append(onset_errors(truth, [(p.symbol, p.start_ms, p.end_ms) for p in sa.phonemes]))
            ed_all.append(onset_errors(truth, [(p.symbol, p.start_ms, p.end_ms) for p in sd.phonemes]))
            n_cues += len(rep.cues)
            n_fb += len(rep.cues) - rep.n_audio
        ea, ed = np.concatenate(ea_all), np.concatenate(ed_all)
        hist[name] = (ea, ed)
        if name in POOLED:
            pooled_a.append(ea)
            pooled_d.append(ed)
        a, d = _stats(ea), _stats(ed)
        rows.append({"condition": name, "bed": bed, "snr_db": round(float(np.mean(snrs)), 1),
                     "programmes": len(seeds), "cues": n_cues, "fallbacks": n_fb,
                     "audio_median_ms": a["median_ms"], "audio_p95_ms": a["p95_ms"],
                     "audio_within_50ms": a["within_50ms"],
                     "duration_median_ms": d["median_ms"], "duration_p95_ms": d["p95_ms"],
                     "phonemes": a["n"]})
        print(f"  {name:<12} audio median {a['median_ms']:.0f} p95 {a['p95_ms']:.0f} ms | "
              f"duration median {d['median_ms']:.0f} p95 {d['p95_ms']:.0f} ms | "
              f"{n_fb}/{n_cues} fallbacks", flush=True)
    pa, pd = np.concatenate(pooled_a), np.concatenate(pooled_d)
    headline = {"audio": _stats(pa), "duration": _stats(pd),
                "material": "conditions " + ", ".join(POOLED) + " pooled (SNR drawn 6-18 dB music, "
                            "8-22 dB noise; varied+room at 10 dB), 60 s programmes"}
    _plot_errors(results_dir / "timing_errors.png", hist)
    return rows, headline


def _plot_errors(path: pathlib.Path, hist: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for name, (ea, ed) in hist.items():
        for k, e in enumerate((ea, ed)):
            x = np.sort(e)
            ax[k].plot(x, np.arange(1, len(x) + 1) / max(1, len(x)), label=name)
    for k, t in enumerate(("audio alignment", "duration model (no audio)")):
        ax[k].set_xscale("symlog", linthresh=10)
        ax[k].set_xlabel("|phoneme onset error| (ms)")
        ax[k].set_title(t)
        ax[k].axvline(30, color="grey", lw=0.5)
        ax[k].axvline(80, color="grey", lw=0.5, ls="--")
        ax[k].grid(alpha=0.3)
    ax[0].set_ylabel("fraction of phonemes")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def vad_compare(work: pathlib.Path) -> list[dict]:
    from encoder import vad
    rows = []
    for bed, seeds in (("music", (601, 602)), ("noise", (611, 612)), ("none", (621,))):
        progs = [make_programme(s, PROGRAMME_S, bed=bed) for s in seeds]
        for backend in ("silero", "webrtc", "energy"):
            det = vad.detector(backend)
            miss, fa, err, cpu, secs = [], [], [], 0.0, 0.0
            ea = []
            for P in progs:
                x16 = vad.to_16k(P.samples, P.sample_rate)
                t = time.process_time()
                p = det.probabilities(x16)
                cpu += time.process_time() - t
                secs += len(x16) / vad.RATE
                truth = np.zeros(len(p), bool)
                for u in P.utterances:
                    for _, a, b in u.phonemes:
                        truth[a // vad.FRAME_MS:b // vad.FRAME_MS] = True
                seg = vad.VadResult(p, vad.segments(p, det.threshold)).speech_mask()
                miss.append(np.mean(~seg[truth]))
                fa.append(np.mean(seg[~truth]))
                err.append(np.mean(seg != truth))
                sa, _ = score_programme(P, work, "vad", vad_backend=backend)
                ea.append(onset_errors(P.truth(), [(q.symbol, q.start_ms, q.end_ms) for q in sa.phonemes]))
            e = np.concatenate(ea)
            rows.append({"bed": bed, "vad": backend, "frame_error": round(float(np.mean(err)), 3),
                         "speech_missed": round(float(np.mean(miss)), 3),
                         "false_alarm": round(float(np.mean(fa)), 3),
                         "cpu_s_per_hour": round(cpu / secs * 3600, 1),
                         "align_median_ms": round(float(np.median(e)), 1),
                         "align_p95_ms": round(float(np.percentile(e, 95)), 1)})
            print(f"  vad {bed:<6} {backend:<7} frame error {rows[-1]['frame_error']:.3f} "
                  f"align p95 {rows[-1]['align_p95_ms']:.0f} ms", flush=True)
    return rows


def speed(work: pathlib.Path, minutes: int = 90) -> dict:
    """Score a generated programme of ``minutes`` (16 kHz audio, already decoded) on one core."""
    from encoder import frontend
    from encoder import timing as etiming
    from encoder.align import RATE
    t0 = time.monotonic()
    P = make_programme(900, minutes * 60, bed="music", sr=RATE, merge_prob=0.3)
    gen_s = time.monotonic() - t0
    path = work / "long.srt"
    path.write_text(P.srt(), encoding="utf-8")
    c0, w0 = time.process_time(), time.monotonic()
    an = frontend.analyze_subtitles(str(path))
    c1, w1 = time.process_time(), time.monotonic()
    score, rep = etiming.score_analysis(an, P.samples, P.sample_rate)
    c2, w2 = time.process_time(), time.monotonic()
    e = onset_errors(P.truth(), [(p.symbol, p.start_ms, p.end_ms) for p in score.phonemes])
    # decoding: ffmpeg reads a 10-minute 48 kHz stereo AAC file and resamples it to 16 kHz mono
    dec = _decode_cost(work, P)
    return {"programme_min": minutes, "cues": len(an.cues), "phonemes": len(score.phonemes),
            "keys": len(score.keys), "aligned_to_audio": rep.n_audio,
            "frontend_cpu_s": round(c1 - c0, 1), "timing_cpu_s": round(c2 - c1, 1),
            "total_cpu_s": round(c2 - c0, 1), "total_wall_s": round(w2 - w0, 1),
            "generation_s": round(gen_s, 1), "onset_median_ms": round(float(np.median(e)), 1),
            "onset_p95_ms": round(float(np.percentile(e, 95)), 1),
            "decode_cpu_s_per_90min": dec}


def _decode_cost(work: pathlib.Path, P: Programme) -> float | None:
    from codec.media import run_ffmpeg
    from encoder import timing as etiming
    import soundfile as sf
    wav = work / "ten.wav"
    n = min(len(P.samples), 600 * P.sample_rate)
    sf.write(wav, P.samples[:n], P.sample_rate)
    aac = work / "ten.m4a"
    run_ffmpeg(["-i", str(wav), "-ac", "2", "-ar", "48000", "-c:a", "aac", "-b:a", "128k", str(aac)], "bench")
    import resource
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    c0 = time.process_time()
    x, _ = etiming.load_audio(str(aac))
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime) + (time.process_time() - c0)
    return round(cpu * (90 * 60) / (n / P.sample_rate), 1)


def _md_table(rows: list[dict]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        out.append("| " + " | ".join("" if r[k] is None else str(r[k]) for k in keys) + " |")
    return "\n".join(out) + "\n"


def main(results_dir: pathlib.Path) -> None:
    import csv
    import tempfile
    results_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bench-timing-") as tmp:
        work = pathlib.Path(tmp)
        print("accuracy (phoneme onsets against the test voice's espeak-ng events)", flush=True)
        rows, headline = accuracy(results_dir, work)
        print("voice activity detectors", flush=True)
        vrows = vad_compare(work)
        print("speed: a 90-minute programme", flush=True)
        sp = speed(work)
        print(f"  {sp}", flush=True)
    out = {"headline": headline, "conditions": rows, "vad": vrows, "speed": sp}
    (results_dir / "timing.json").write_text(json.dumps(out, indent=1, ensure_ascii=False), encoding="utf-8")
    with open(results_dir / "timing.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(results_dir / "vad.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(vrows[0]))
        w.writeheader()
        w.writerows(vrows)
    a, d = headline["audio"], headline["duration"]
    md = ["# Timing: phoneme-onset error (`make bench`, bench/bench_timing.py)", "",
          f"Pooled: {headline['material']}.", "",
          "| method | phonemes | median (ms) | 95th pct (ms) | within 50 ms |", "|---|---|---|---|---|",
          f"| audio alignment | {a['n']} | {a['median_ms']:.0f} | {a['p95_ms']:.0f} | {a['within_50ms']:.1%} |",
          f"| duration model alone | {d['n']} | {d['median_ms']:.0f} | {d['p95_ms']:.0f} | {d['within_50ms']:.1%} |",
          "", "Targets: median <= 30 ms, 95th percentile <= 80 ms with audio alignment.", "",
          "## By condition", "", _md_table(rows),
          "## Speed", "",
          f"A {sp['programme_min']}-minute programme ({sp['cues']} cues, {sp['phonemes']} phonemes), "
          f"audio decoded at 16 kHz: front end {sp['frontend_cpu_s']} s + timing {sp['timing_cpu_s']} s "
          f"= **{sp['total_cpu_s']} s CPU** ({sp['total_wall_s']} s wall on a shared machine); "
          f"{sp['aligned_to_audio']} of {sp['cues']} cues aligned, onset median {sp['onset_median_ms']:.0f} ms, "
          f"p95 {sp['onset_p95_ms']:.0f} ms. Decoding the audio from 48 kHz stereo AAC with ffmpeg "
          f"(`cuecast score --media`) adds about {sp['decode_cpu_s_per_90min']} s CPU "
          f"(measured on 10 minutes).", "",
          "![errors](timing_errors.png)", ""]
    (results_dir / "timing.md").write_text("\n".join(md), encoding="utf-8")
    (results_dir / "vad.md").write_text("# Voice activity detectors (bench/bench_timing.py)\n\n"
                                        "Frame error against the phonemes' true extent (10 ms frames, after "
                                        "segmenting), and the alignment error with each detector.\n\n"
                                        + _md_table(vrows), encoding="utf-8")
