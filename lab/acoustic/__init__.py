"""The phonetic acoustic model's lab: its training corpus (``corpus``), its training and export to
ONNX (``train``); ``python -m lab.acoustic train`` (``make models``) rebuilds
``encoder/data/acoustic_fr.onnx``. The run-time forward pass and the forced alignment are in
``encoder.acoustic``."""
