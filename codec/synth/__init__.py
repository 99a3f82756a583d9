"""The synthesizer: gestural score -> the virtual cuer's parameter tracks (paper §V).

input:  a gestural score (``codec.score.Score``: keys with shape/placement
        onset and target times, phonemes with times), the trained models
        (``codec.cuer.models``) and the unit dictionary
        (``codec/data/synth/units.npz``, built from corpora 2 and 3 by
        ``cuecast synth build``: ``lab.synth.build``);
output: ``Tracks``: 29 parameters per frame (``codec.cuer.PARAM_SLICES``
        order: pmH 5, paH 12, pmF 5, paF 7) at any frame rate, and the 113
        markers through the models.

Hand and head come from *dikeys* (the motion between two successive key
targets), the lips from *diphones* (middle of a phoneme to the middle of the
next); both are selected (Hunt & Black: duration fit + join cost), warped so
their targets fall on the score's times, concatenated and smoothed by the
anticipatory procedure of Bailly (2002) (Fig. 10 of the paper).

Both the encoder and the decoder run this: float64 numpy, elementwise
arithmetic and fixed iteration orders only (no BLAS reductions in the
parameter path), so that the same score, models and dictionary give the same
bytes everywhere.
"""

from .dictionary import Dictionary, load
from .synthesizer import Synthesizer, Tracks

__all__ = ["Dictionary", "Synthesizer", "Tracks", "load"]
