"""The virtual cuer: the reference cuer (an anatomical hand and a face that
cue French), its motion-capture corpora, and the paper's statistical hand and
face models trained from markers (Gibert, Bailly et al. 2005, §II-III).

Parameter order, fixed for the stream and the renderer (N_PARAMS = 29):
hand motion pmH (5), hand shape paH (12), head motion pmF (5), face paF (7).
"""

N_HAND_MOTION = 5
N_HAND_SHAPE = 12
N_HEAD_MOTION = 5
N_FACE = 7
N_PARAMS = N_HAND_MOTION + N_HAND_SHAPE + N_HEAD_MOTION + N_FACE
#: slices of the 29-parameter frame vector
PARAM_SLICES = {
    "pmH": slice(0, 5),
    "paH": slice(5, 17),
    "pmF": slice(17, 22),
    "paF": slice(22, 29),
}
#: motion-capture frame rate of the corpora (Hz)
RATE_HZ = 120
