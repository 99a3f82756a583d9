"""French speech synthesis with espeak-ng, with the phonemes' sample positions.

input:  French text (UTF-8), or espeak phoneme mnemonics in ``[[...]]``;
        a voice (``fr``, ``fr-be``, ``fr-ch``, optionally ``+f1``..``+m8``), a
        rate (words per minute), a pitch (0-100);
output: ``Speech``: float32 mono samples at ``sample_rate`` (48 kHz by
        default) and the phonemes espeak-ng spoke, each as
        ``(symbol, start_sample, end_sample)``; symbols are the LPC chart's
        (``codec.chart.normalize``) where espeak's IPA maps onto it, otherwise
        espeak's own IPA (``"_"`` for its pauses).

The library is driven through ctypes in synchronous mode: ``espeak_Synth``
calls our callback with blocks of 16-bit samples at 22 050 Hz and the
``espeakEVENT_PHONEME`` events, whose ``sample`` field is the position of the
phoneme's start in the output. The samples are then resampled to the rate
asked for (polyphase, exact integer ratio) and the positions mapped with
integer arithmetic.

espeak-ng keeps its state in process globals (voice, parameters, callback).
We load a private copy of the shared object, so that other users of
espeak-ng in the process (phonemizer) keep their own state, and serialize
every call with a lock.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache

import numpy as np

from codec import chart
from codec.errors import CuecastError, InputError, PhonemeError

# --- espeak-ng's C API (speak_lib.h) ---------------------------------------
AUDIO_OUTPUT_SYNCHRONOUS = 2
espeakINITIALIZE_PHONEME_EVENTS = 0x0001
espeakINITIALIZE_PHONEME_IPA = 0x0002
espeakINITIALIZE_DONT_EXIT = 0x8000
espeakCHARS_UTF8 = 1
espeakPHONEMES = 0x100
espeakENDPAUSE = 0x1000
POS_CHARACTER = 1

espeakEVENT_LIST_TERMINATED = 0
espeakEVENT_WORD = 1
espeakEVENT_SENTENCE = 2
espeakEVENT_END = 5
espeakEVENT_MSG_TERMINATED = 6
espeakEVENT_PHONEME = 7
espeakEVENT_SAMPLERATE = 8

espeakRATE, espeakVOLUME, espeakPITCH, espeakRANGE, espeakPUNCTUATION, espeakCAPITALS, espeakWORDGAP = range(1, 8)
EE_OK = 0


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint),
                ("text_position", ctypes.c_int), ("length", ctypes.c_int),
                ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", _EventId)]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.POINTER(_Event))

#: French voices espeak-ng ships (language names), and its voice variants
VOICES = ("fr", "fr-be", "fr-ch")
VARIANTS = tuple(f"f{i}" for i in range(1, 6)) + tuple(f"m{i}" for i in range(1, 9))
DEFAULT_RATE = 160
DEFAULT_PITCH = 50
RATE_RANGE = (80, 450)

_LOCK = threading.Lock()


@dataclass
class Speech:
    """Synthesized speech: samples and the phonemes' sample intervals."""
    samples: np.ndarray  # float32, mono, in [-1, 1]
    sample_rate: int
    phonemes: list[tuple[str, int, int]]
    voice: str = "fr"
    rate: int = DEFAULT_RATE

    @property
    def duration_ms(self) -> int:
        return len(self.samples) * 1000 // self.sample_rate

    def spoken(self) -> list[tuple[str, int, int]]:
        """The phonemes that are in the chart (pauses and unmapped sounds left out)."""
        inv = chart.table()
        return [p for p in self.phonemes if p[0] in inv]

    def phoneme_times_ms(self) -> list[tuple[str, int, int]]:
        """Chart phonemes with start and end in integer ms."""
        sr = self.sample_rate
        return [(s, a * 1000 // sr, b * 1000 // sr) for s, a, b in self.spoken()]


class _Engine:
    """One private instance of libespeak-ng."""

    def __init__(self) -> None:
        try:
            import espeakng_loader
            src = espeakng_loader.get_library_path()
            data = espeakng_loader.get_data_path()
        except (ImportError, RuntimeError) as e:
            raise CuecastError(f"espeak-ng is not available ({e}); install espeakng-loader") from None
        self._dir = tempfile.mkdtemp(prefix="cuecast-espeak-")
        path = os.path.join(self._dir, os.path.basename(src))
        shutil.copyfile(src, path)
        lib = ctypes.CDLL(path)
        os.unlink(path)  # the mapping stays; nothing is left on disk
        os.rmdir(self._dir)
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_Initialize.restype = ctypes.c_int
        lib.espeak_SetSynthCallback.argtypes = [_CALLBACK]
        lib.espeak_SetSynthCallback.restype = None
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        lib.espeak_SetVoiceByName.restype = ctypes.c_int
        lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.espeak_SetParameter.restype = ctypes.c_int
        lib.espeak_Synth.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int,
                                     ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_uint),
                                     ctypes.c_void_p]
        lib.espeak_Synth.restype = ctypes.c_int
        lib.espeak_Synchronize.restype = ctypes.c_int
        rate = lib.espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, data.encode(),
                                     espeakINITIALIZE_PHONEME_EVENTS | espeakINITIALIZE_PHONEME_IPA
                                     | espeakINITIALIZE_DONT_EXIT)
        if rate <= 0:
            raise CuecastError(f"espeak-ng did not start (data in {data}); reinstall espeakng-loader")
        self.lib, self.native_rate = lib, rate
        self._chunks: list[np.ndarray] = []
        self._events: list[tuple[int, str]] = []
        self._cb = _CALLBACK(self._callback)  # keep a reference: C holds the pointer
        lib.espeak_SetSynthCallback(self._cb)
        self._voice = None

    def _callback(self, wav, n, events) -> int:
        if n > 0 and wav:
            self._chunks.append(np.ctypeslib.as_array(wav, shape=(n,)).copy())
        i = 0
        while True:
            ev = events[i]
            if ev.type == espeakEVENT_LIST_TERMINATED:
                break
            if ev.type == espeakEVENT_PHONEME:
                self._events.append((int(ev.sample), ev.id.string.decode("utf-8", "replace")))
            i += 1
        return 0

    def synth(self, text: str, voice: str, rate: int, pitch: int, pitch_range: int,
              word_gap: int, flags: int) -> tuple[np.ndarray, list[tuple[int, str]]]:
        if voice != self._voice:
            if self.lib.espeak_SetVoiceByName(voice.encode()) != EE_OK:
                raise InputError(f"espeak-ng has no voice {voice!r}; use one of "
                                 f"{', '.join(VOICES)} optionally with +{'/+'.join(VARIANTS[:3])}...")
            self._voice = voice
        self.lib.espeak_SetParameter(espeakRATE, rate, 0)
        self.lib.espeak_SetParameter(espeakPITCH, pitch, 0)
        self.lib.espeak_SetParameter(espeakRANGE, pitch_range, 0)
        self.lib.espeak_SetParameter(espeakWORDGAP, word_gap, 0)
        self._chunks, self._events = [], []
        buf = text.encode("utf-8") + b"\0"
        err = self.lib.espeak_Synth(buf, len(buf), 0, POS_CHARACTER, 0, flags, None, None)
        if err != EE_OK:
            raise CuecastError(f"espeak-ng could not synthesize {text[:40]!r} (error {err})")
        self.lib.espeak_Synchronize()
        wav = np.concatenate(self._chunks) if self._chunks else np.zeros(0, np.int16)
        return wav, list(self._events)


@lru_cache(maxsize=1)
def _engine() -> _Engine:
    return _Engine()


def native_rate() -> int:
    """espeak-ng's own output rate (22 050 Hz): synthesizing at it skips the resampling."""
    with _LOCK:
        return _engine().native_rate


def _voice_name(voice: str) -> str:
    base, _, variant = voice.partition("+")
    base = {"fr-be": "fr-be", "fr-ch": "fr-ch", "fr": "fr", "fr-fr": "fr"}.get(base.lower(), base)
    if variant and variant not in VARIANTS:
        # espeak-ng also knows named variants (e.g. "Denis"); let it decide
        pass
    return f"{base}+{variant}" if variant else base


_VOWEL_IPA = {p for p, ph in chart.table().items() if ph.is_vowel}


def map_ipa(ipa: str) -> list[str]:
    """espeak-ng's IPA for one phoneme event -> chart symbols (possibly several, or none).

    Stress and length marks go; ``ɑ`` is ``a``; an unknown sound is kept as it is.
    """
    s = "".join(ch for ch in ipa if ch not in "ˈˌːˑ'-_")
    if not s:
        return []
    try:
        return [chart.normalize(s)]
    except PhonemeError:
        pass
    try:
        return chart.split_phonemes(s)
    except PhonemeError:
        return [s]


def _map_events(events: list[tuple[int, str]], n_native: int) -> list[tuple[str, int, int]]:
    """Events -> (symbol, start, end) at the native rate; pauses are "_"."""
    out: list[tuple[str, int, int]] = []
    evs = sorted(events, key=lambda e: e[0])
    for i, (pos, ipa) in enumerate(evs):
        end = evs[i + 1][0] if i + 1 < len(evs) else n_native
        end = max(end, pos)
        syms = map_ipa(ipa)
        if not syms:
            out.append(("_", pos, end))
            continue
        # several chart symbols in one event (rare): share the interval evenly
        k = len(syms)
        for j, s in enumerate(syms):
            a = pos + (end - pos) * j // k
            b = pos + (end - pos) * (j + 1) // k
            out.append((s, a, b))
    # the glide ɥ: espeak writes it as y before a vowel (nuage -> nyaʒ)
    for i in range(len(out) - 1):
        if out[i][0] == "y" and out[i + 1][0] in _VOWEL_IPA:
            out[i] = ("ɥ", out[i][1], out[i][2])
    # merge consecutive pauses
    merged: list[tuple[str, int, int]] = []
    for p in out:
        if merged and p[0] == "_" and merged[-1][0] == "_":
            merged[-1] = ("_", merged[-1][1], p[2])
        else:
            merged.append(p)
    return [p for p in merged if p[2] > p[1] or p[0] != "_"]


def resample(x: np.ndarray, src: int, dst: int) -> np.ndarray:
    """Polyphase resampling by the exact ratio dst/src (float32 out)."""
    if src == dst:
        return x.astype(np.float32, copy=False)
    from scipy.signal import resample_poly
    r = Fraction(dst, src)
    return resample_poly(x.astype(np.float64), r.numerator, r.denominator).astype(np.float32)


def synthesize(text: str, voice: str = "fr", rate: int = DEFAULT_RATE, pitch: int = DEFAULT_PITCH,
               sample_rate: int = 48000, pitch_range: int = 50, word_gap: int = 0) -> Speech:
    """Speak ``text`` in French; return the samples and the phonemes' sample intervals.

    ``text`` may be espeak phoneme mnemonics in ``[[...]]`` (espeak-ng reads
    them inline). ``rate`` is in words per minute (80-450), ``pitch`` and
    ``pitch_range`` 0-100, ``word_gap`` extra pause between words in units
    of 10 ms.

    espeak-ng carries state from one utterance to the next inside the
    library: the same text spoken twice in a process differs by a few
    milliseconds of timing (not reproducible by espeak_ng_SetRandSeed); the
    phoneme positions are those of the rendition returned.
    """
    if not isinstance(text, str) or not text.strip():
        raise InputError("nothing to synthesize: the text is empty")
    if not (RATE_RANGE[0] <= rate <= RATE_RANGE[1]):
        raise InputError(f"speaking rate {rate} is outside espeak-ng's {RATE_RANGE[0]}-{RATE_RANGE[1]} words/min")
    if not (0 <= pitch <= 100) or not (0 <= pitch_range <= 100):
        raise InputError(f"pitch {pitch} / range {pitch_range} must be within 0-100")
    if sample_rate < 8000:
        raise InputError(f"sample rate {sample_rate} Hz is too low for speech")
    flags = espeakCHARS_UTF8 | espeakENDPAUSE | espeakPHONEMES
    with _LOCK:
        eng = _engine()
        wav, events = eng.synth(text, _voice_name(voice), int(rate), int(pitch), int(pitch_range),
                                int(word_gap), flags)
        native = eng.native_rate
    phon = _map_events(events, len(wav))
    x = wav.astype(np.float32) / 32768.0
    y = resample(x, native, sample_rate)
    r = Fraction(sample_rate, native)
    n = len(y)
    phon = [(s, min(n, a * r.numerator // r.denominator), min(n, b * r.numerator // r.denominator))
            for s, a, b in phon]
    return Speech(y, sample_rate, phon, voice, int(rate))
