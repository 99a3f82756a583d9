"""lab.acoustic: the training corpus's labels, and the ONNX export computing what training did."""

import numpy as np
import pytest

from encoder import acoustic
from lab.acoustic import corpus, train


@pytest.fixture(scope="module")
def pieces():
    from cuecast.material.voices import espeak_split
    voices = list(espeak_split()[0])[:6]
    return [corpus.programme(k, voices, corpus.sentences()[:5], seconds=8.0) for k in range(2)]


@pytest.mark.slow
def test_the_corpus_labels_speech_with_chart_phonemes_and_the_rest_as_non_speech(pieces):
    sil = acoustic.CLASSES.index(acoustic.SIL)
    for p in pieces:
        assert p.feats.shape == (len(p.labels), acoustic.N_MELS)
        speech = p.labels != sil
        assert 0.2 < speech.mean() < 0.9
        assert len(set(p.labels[speech].tolist())) > 10


@pytest.mark.slow
def test_the_exported_graph_computes_what_the_network_does(pieces, tmp_path):
    net = train.train([p.feats for p in pieces], [p.labels for p in pieces],
                      ([pieces[0].feats], [pieces[0].labels]), epochs=1, log=lambda s: None, freq_mask=4)
    path = tmp_path / "m.onnx"
    train.to_onnx(net, str(path), {"test": "yes"})
    f = pieces[1].feats
    _, ref = train.forward(net, train.stack(f, np.arange(len(f))))
    got = acoustic.Model(str(path)).log_posteriors(f, block=300)
    assert np.abs(got - ref).max() < 1e-3
