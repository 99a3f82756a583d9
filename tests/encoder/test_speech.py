"""encoder.speech: espeak-ng synthesis with phoneme sample positions."""

import threading

import numpy as np
import pytest

from codec import chart
from codec.errors import InputError
from encoder import speech


def test_synthesize_returns_48k_float_samples_and_chart_phonemes():
    s = speech.synthesize("Bonjour, il fait beau.")
    assert s.sample_rate == 48000
    assert s.samples.dtype == np.float32
    assert 0.01 < float(np.abs(s.samples).max()) <= 1.0
    syms = [p[0] for p in s.spoken()]
    assert syms[:5] == ["b", "ɔ̃", "ʒ", "u", "ʁ"]
    assert all(sym in chart.table() for sym in syms)


def test_phoneme_intervals_are_ordered_inside_the_signal_and_carry_energy():
    s = speech.synthesize("Les enfants jouent dans le jardin.", voice="fr+f2", rate=190)
    n = len(s.samples)
    prev_end = 0
    for _sym, a, b in s.phonemes:
        assert 0 <= a <= b <= n
        assert a >= prev_end - 1
        prev_end = b
    # vowels are voiced: more energy than the pauses espeak reports
    x = s.samples.astype(np.float64)
    vow = [np.mean(x[a:b] ** 2) for sym, a, b in s.spoken() if chart.is_vowel(sym) and b - a > 480]
    pau = [np.mean(x[a:b] ** 2) for sym, a, b in s.phonemes if sym == "_" and b - a > 480]
    assert vow and pau
    assert np.median(vow) > 100 * (np.median(pau) + 1e-12)


def test_faster_rate_gives_shorter_speech_and_other_voice_other_signal():
    slow = speech.synthesize("Nous partirons demain matin.", rate=120)
    fast = speech.synthesize("Nous partirons demain matin.", rate=260)
    assert fast.duration_ms < 0.75 * slow.duration_ms
    other = speech.synthesize("Nous partirons demain matin.", voice="fr-be+m3", rate=120)
    m = min(len(slow.samples), len(other.samples))
    assert not np.allclose(slow.samples[:m], other.samples[:m])


def test_glide_written_y_by_espeak_is_mapped_to_the_chart_glide():
    s = speech.synthesize("un nuage")
    assert "ɥ" in [p[0] for p in s.spoken()]


def test_other_sample_rates_scale_the_positions():
    a = speech.synthesize("Merci beaucoup.", sample_rate=48000)
    b = speech.synthesize("Merci beaucoup.", sample_rate=16000)
    # espeak's timing differs by a few ms between renditions (library state)
    assert abs(len(a.samples) - 3 * len(b.samples)) <= 480
    assert [p[0] for p in a.phonemes] == [p[0] for p in b.phonemes]
    for (_sa, xa, _), (_sb, xb, _) in zip(a.phonemes, b.phonemes):
        assert abs(xa - 3 * xb) <= 480


def test_concurrent_calls_are_serialized_and_give_the_same_phonemes():
    ref = speech.synthesize("Le train arrive en gare.")
    out = []
    ts = [threading.Thread(target=lambda: out.append(speech.synthesize("Le train arrive en gare.")))
          for _ in range(3)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert len(out) == 3
    for o in out:
        assert [p[0] for p in o.phonemes] == [p[0] for p in ref.phonemes]
        assert abs(len(o.samples) - len(ref.samples)) < 480
        # interleaved callbacks would mix two signals: the envelope would not match
        assert np.corrcoef(envelope(o.samples, len(ref.samples)), envelope(ref.samples, len(ref.samples)))[0, 1] > 0.8


def envelope(x, n):
    """RMS in 20 ms frames over the first n samples (zero-padded)."""
    y = np.zeros(n, np.float64)
    k = min(n, len(x))
    y[:k] = x[:k]
    f = 960
    m = n // f
    return np.sqrt((y[: m * f].reshape(m, f) ** 2).mean(1))


@pytest.mark.parametrize("kw", [{"text": "  "}, {"text": "a", "rate": 20}, {"text": "a", "pitch": 300},
                                {"text": "a", "voice": "xx-nothing"}])
def test_bad_arguments_raise_input_errors(kw):
    with pytest.raises(InputError):
        speech.synthesize(**kw)


def test_phoneme_mnemonics_in_double_brackets_are_spoken_as_phonemes():
    s = speech.synthesize("[[bO~Zu:R]]")
    assert [p[0] for p in s.spoken()] == ["b", "ɔ̃", "ʒ", "u", "ʁ"]
