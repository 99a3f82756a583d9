"""The audio carrier's held-out-style corpus: programmes harder than the bench's own material.

Every piece is French speech (espeak-ng) in a host a watermark finds hard, generated in code with
voices, rates, sentences and music seeds that nothing in cuecast was tuned on (the bench's
material uses ``fr``, ``fr+f2``, ``fr+m3``, ``fr-be``, ``fr+f4`` at 140-190 words a minute and
``cuecast.material.music.SENTENCES``; the timing bench ``cuecast.material.timed.TEST_VOICES``):

    chords      speech about 12 dB over sustained chords (pads) and a soft beat
    piano       speech over sparse piano notes with gaps
    solo-dry    a solo voice, dry, nothing between words but 16-bit dither
    solo-room   a solo voice in a small room (reverberation) with room tone (pink noise, hum) 50 dB under it
    dialogue    two voices in turn (the second 4 dB quieter), sometimes overlapping, faint room tone
    dense       speech over dense, loud music (distorted chords, drums) about 8 dB under it
    silence     speech with digital silence between sentences (1-3 s of zeros, hard starts from zero)

each at -23 LUFS (EBU R128 programme loudness) and at -31 LUFS (a quiet programme), 48 kHz
stereo. A piece knows its speech (``speech_spans``: samples where a voice sounds) and its
subtitles (one cue per utterance, ``cues``), so that capacity can be measured during speech and
the key layer can be sent through the whole encoder.

    pieces = build_corpus(seconds=40)            # list[Piece], deterministic
    piece.audio, piece.speech_spans, piece.cues, piece.srt()

Recorded material (``cuecast.material.recorded``, Debian packages) is added by the bench when
that module is there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SR = 48000
KINDS = ("chords", "piano", "solo-dry", "solo-room", "dialogue", "dense", "silence")
LEVELS = (-23.0, -31.0)

#: voices no part of cuecast was tuned on (see the module doc)
VOICES = ("fr+f1", "fr-ch+m4", "fr-be+m8", "fr+f5", "fr-ch+f3", "fr+m7", "fr-be+m1", "fr+f3")
RATES = (125, 225)

SENTENCES = (
    "Les négociations entre les syndicats et la direction ont repris hier soir à Toulouse.",
    "Au large de Marseille, un voilier a été secouru par les sauveteurs en mer.",
    "La récolte des pommes s'annonce excellente dans le Limousin cette année.",
    "Je ne sais pas si tu te souviens de cette maison au bord du lac.",
    "Il faudra bien qu'on en parle un jour, toi et moi.",
    "Le conseil municipal a voté la rénovation de la piscine olympique.",
    "Mesdames et messieurs, le spectacle va commencer dans quelques instants.",
    "Les chercheurs ont découvert une nouvelle espèce de papillon en Guyane.",
    "Attention, le train en provenance de Bordeaux entre en gare voie trois.",
    "Pourquoi est-ce que tu n'as rien dit quand il est parti ?",
    "La température a chuté de dix degrés en une seule nuit dans le Jura.",
    "Notre invitée publie cette semaine son premier roman, une histoire de famille.",
    "Les automobilistes sont invités à réduire leur vitesse sur l'autoroute du soleil.",
    "On raconte que le vieux meunier cachait son trésor sous le moulin.",
    "Le festival de jazz accueillera plus de cent musiciens venus du monde entier.",
    "Tu reviendras me voir avant la fin de l'été, n'est-ce pas ?",
    "Une panne d'électricité a privé de courant trois mille foyers ce matin.",
    "Le chef nous présente aujourd'hui une recette de soupe au potiron.",
    "Les enfants ont planté des arbres tout autour de la nouvelle école.",
    "Quelle drôle d'idée de partir en vacances au mois de novembre !",
)


@dataclass
class Cue:
    start_ms: int
    end_ms: int
    text: str


@dataclass
class Piece:
    name: str                      #: e.g. "chords-23"
    kind: str
    lufs: float
    audio: np.ndarray              #: (n, 2) float64 at SR
    speech_spans: list[tuple[int, int]] = field(default_factory=list)   #: samples
    cues: list[Cue] = field(default_factory=list)
    source: str = "generated"      #: or the Debian package of recorded material
    licence: str = "generated in code (cuecast/material/carrier_corpus.py)"

    @property
    def seconds(self) -> float:
        return len(self.audio) / SR

    def srt(self) -> str:
        from cuecast.material.programmes import srt_time
        return "".join(f"{i}\n{srt_time(c.start_ms)} --> {srt_time(c.end_ms)}\n{c.text}\n\n"
                       for i, c in enumerate(self.cues, 1))

    def speech_mask(self) -> np.ndarray:
        m = np.zeros(len(self.audio), bool)
        for a, b in self.speech_spans:
            m[a:b] = True
        return m


# --- speech --------------------------------------------------------------------------------

def _utterance(rng, voice: str | None = None):
    """(samples from first to last phoneme, text, voice)."""
    from encoder import speech
    text = SENTENCES[int(rng.integers(len(SENTENCES)))]
    voice = voice or VOICES[int(rng.integers(len(VOICES)))]
    sp = speech.synthesize(text, voice=voice, rate=int(rng.integers(*RATES)), pitch=int(rng.integers(25, 76)),
                           sample_rate=SR)
    ph = sp.spoken()
    x = sp.samples[ph[0][1]:ph[-1][2]].astype(np.float64) if ph else sp.samples.astype(np.float64)
    return x, text, voice


def speech_line(n: int, rng, pause_s=(0.25, 0.9), voices: tuple[str, ...] | None = None,
                gains_db: tuple[float, ...] = (0.0,), silence_s=(0.0, 0.0), overlap: float = 0.0):
    """A mono speech track of n samples: utterances with pauses; (track, spans, cues).

    ``voices`` alternate (a dialogue) with their ``gains_db``; every third pause gets
    ``silence_s`` more; ``overlap`` is the chance that the next utterance starts before the last ends.
    """
    y = np.zeros(n)
    spans, cues = [], []
    at = int(rng.uniform(1.2, 2.0) * SR)
    turn = 0
    while True:
        v = voices[turn % len(voices)] if voices else None
        x, text, _ = _utterance(rng, v)
        g = 10 ** (gains_db[turn % len(gains_db)] / 20)
        if at + len(x) > n - SR // 2:
            break
        y[at:at + len(x)] += g * x / (np.sqrt(np.mean(x ** 2)) + 1e-9) * 0.1
        spans.append((at, at + len(x)))
        cues.append(Cue(at * 1000 // SR, (at + len(x)) * 1000 // SR + 200, text))
        turn += 1
        gap = rng.uniform(*pause_s)
        if turn % 3 == 0 and silence_s[1] > 0:
            gap += rng.uniform(*silence_s)
        if overlap and rng.random() < overlap:
            gap = -rng.uniform(0.2, 0.6)
        at = max(spans[-1][0] + SR // 2, at + len(x) + int(gap * SR))
    return y, _merge(spans), cues


def _merge(spans):
    out = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


# --- hosts ---------------------------------------------------------------------------------

def _room_ir(rng, rt60: float) -> np.ndarray:
    t = np.arange(int(rt60 * SR)) / SR
    h = rng.standard_normal(len(t)) * np.exp(-6.9 * t / rt60)
    h[:int(0.004 * SR)] = 0
    h *= 0.45 / np.sqrt(np.sum(h ** 2))
    h[0] = 1.0
    return h


def _room_tone(n: int, rng) -> np.ndarray:
    """Pink noise with a 50 Hz hum and its harmonics, unit RMS."""
    from scipy.signal import lfilter
    w = rng.standard_normal(n)
    pink = lfilter([0.049922035, -0.095993537, 0.050612699, -0.004408786], [1, -2.494956002, 2.017265875,
                                                                         -0.522189400], w)
    t = np.arange(n) / SR
    hum = sum(np.sin(2 * np.pi * 50 * k * t + rng.uniform(0, 6.3)) / k for k in (1, 2, 3, 5))
    x = pink / np.std(pink) + 0.3 * hum
    return x / np.std(x)


def _soft_beat(n: int, rng) -> np.ndarray:
    """A quiet kick on every beat and a closed hat on the off-beats, mono, unit peak."""
    bpm = rng.uniform(80, 110)
    beat = int(SR * 60 / bpm)
    t = np.arange(int(0.3 * SR)) / SR
    kick = np.sin(2 * np.pi * np.cumsum(50 + 60 * np.exp(-t / 0.03)) / SR) * np.exp(-t / 0.12)
    hat = rng.standard_normal(len(t)) * np.exp(-t / 0.015)
    hat = np.diff(hat, prepend=0.0) * 0.15
    y = np.zeros(n + len(t))
    for at in range(0, n, beat):
        y[at:at + len(t)] += kick
        y[at + beat // 2:at + beat // 2 + len(t)] += hat[:len(y) - at - beat // 2]
    return y[:n] / np.max(np.abs(y))


def _sine_chords(n: int, rng) -> np.ndarray:
    """Sustained triads of nearly pure tones (three partials a note, slow attack and release), as a
    programme maker would synthesize a bed: the most tonal host, with nothing between the partials."""
    t = np.arange(n) / SR
    y = np.zeros((n, 2))
    root = 130.8 * 2 ** (rng.integers(-2, 5) / 12)
    prog = ([0, 4, 7], [5, 9, 12], [7, 11, 14], [-3, 0, 4])
    span = int(rng.uniform(3.0, 4.5) * SR)
    for j, a in enumerate(range(0, n, span)):
        m = min(span + SR // 2, n - a)
        env = np.minimum(1, np.arange(m) / (0.4 * SR)) * np.minimum(1, (m - np.arange(m)) / (0.5 * SR))
        for c in prog[j % len(prog)]:
            f = root * 2 ** (c / 12)
            for h, amp in ((1, 1.0), (2, 0.35), (3, 0.12)):
                ph = rng.uniform(0, 2 * np.pi)
                tone = amp * np.sin(2 * np.pi * f * h * t[a:a + m] + ph) * env
                y[a:a + m, 0] += tone
                y[a:a + m, 1] += tone * rng.uniform(0.7, 1.0)
    return y


def _bed(kind: str, n: int, seed: int, rng) -> np.ndarray:
    """The host under the speech (stereo, its own loudness), or zeros."""
    from cuecast.material import music as mu
    ms = n * 1000 // SR
    if kind == "chords":
        beat = _soft_beat(n, rng)
        return _sine_chords(n, rng) + 0.12 * np.stack([beat, beat], axis=1)
    if kind == "piano":
        return mu.music(ms, SR, "piano", seed)
    if kind == "dense":
        return mu.music(ms, SR, "rock", seed)
    return np.zeros((n, 2))


#: speech over the bed, dB (drawn in this range)
BED_DB = {"chords": (-13.0, -11.0), "piano": (-16.0, -12.0), "dense": (-9.0, -7.0)}


def build_piece(kind: str, lufs: float = -23.0, seconds: float = 40.0, seed: int = 0) -> Piece:
    """One piece of the corpus (deterministic for its arguments; the two levels share the sound)."""
    from cuecast.material.music import to_loudness
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; one of {', '.join(KINDS)}")
    rng = np.random.default_rng([seed, KINDS.index(kind), 1919])
    n = int(seconds * SR)
    if kind == "dialogue":
        va, vb = rng.choice(VOICES, 2, replace=False)
        sp, spans, cues = speech_line(n, rng, (0.15, 0.6), (str(va), str(vb)), (0.0, -4.0), overlap=0.15)
    elif kind == "silence":
        sp, spans, cues = speech_line(n, rng, (0.3, 0.8), silence_s=(1.0, 3.0))
    else:
        sp, spans, cues = speech_line(n, rng)
    if kind in ("solo-room", "dialogue"):
        from scipy.signal import fftconvolve
        sp = fftconvolve(sp, _room_ir(rng, 0.45 if kind == "solo-room" else 0.3))[:n]
    x = np.stack([sp, sp], axis=1)
    if kind == "solo-room" or kind == "dialogue":
        tone = _room_tone(n, rng) * np.sqrt(np.mean(sp[_mask(spans, n)] ** 2))
        x = x + 10 ** ((-50 if kind == "solo-room" else -55) / 20) * np.stack([tone, np.roll(tone, 999)], axis=1)
    bed = _bed(kind, n, 5000 + seed, rng)
    if kind in BED_DB:
        x = to_loudness(x, SR, -23.0)
        x = x + to_loudness(bed, SR, -23.0) * 10 ** (rng.uniform(*BED_DB[kind]) / 20)
    y = to_loudness(x, SR, lufs)
    if kind == "silence":
        y[~_mask(spans, n)] = 0.0                         # digital silence between sentences, hard edges
    elif kind == "solo-dry":
        d = (rng.random((n, 2)) - rng.random((n, 2))) / 32768       # 16-bit TPDF dither, nothing else
        y = y + d
    return Piece(f"{kind}{int(lufs)}", kind, lufs, y, spans, cues)


def _mask(spans, n):
    m = np.zeros(n, bool)
    for a, b in spans:
        m[a:b] = True
    return m


def build_corpus(seconds: float = 40.0, kinds=KINDS, levels=LEVELS, seed: int = 0) -> list[Piece]:
    return [build_piece(k, lv, seconds, seed) for k in kinds for lv in levels]
