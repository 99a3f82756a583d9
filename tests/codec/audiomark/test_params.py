"""Params: the format apart from the settings, and the settings checked."""

import dataclasses

import numpy as np
import pytest

from codec.audiomark import FORMAT, TUNING, AudioModem, MaskMode, Params

KEY = b"params test key"


def _tables(m: AudioModem) -> list:
    return [m.sync_bins, m.data_bins, m.sync_word, m.bit_order, m.filler, m.sync_u, m.data_u, m.data_dither,
            np.array([m.sync_dither, m.delta, m.delta_sync])]


def test_every_field_is_either_format_or_tuning():
    names = {f.name for f in dataclasses.fields(Params)}
    assert set(FORMAT) | set(TUNING) == names and not set(FORMAT) & set(TUNING)
    assert set(Params().format()) == set(FORMAT)


def test_a_mask_mode_typo_is_refused_not_taken_for_temporal():
    with pytest.raises(ValueError, match="mask_mode 'model-2': one of temporal, tonal, model2"):
        Params(mask_mode="model-2").check()
    with pytest.raises(ValueError, match="mask_mode"):
        AudioModem(48000, KEY, Params(mask_mode="Temporal"))
    with pytest.raises(ValueError, match="frame_format 3"):
        Params(frame_format=3).check()
    for mode in MaskMode:
        Params(mask_mode=mode.value).check()
    assert Params().mask_mode == "temporal" and f"{Params().mask_mode}" == "temporal"


def test_tuning_leaves_the_keyed_tables_as_they_are_and_the_format_does_not():
    ref = _tables(AudioModem(48000, KEY))
    tuned = Params(mask_mode="model2", mask_margin_db=3.0, sync_threshold=0.4, usable_share=0.6, speeds=(1.0,),
                   track_slots=4, settle_passes=0, silence_db=-80.0, hop_floor_db=-60.0)
    assert all(np.array_equal(a, b) for a, b in zip(ref, _tables(AudioModem(48000, KEY, tuned))))
    # the strength is the lattice step the receiver decodes against: part of the format
    other = _tables(AudioModem(48000, KEY, Params(strength_db=-20.0)))
    assert not all(np.array_equal(a, b) for a, b in zip(ref, other))
