"""The synthesizer's laboratory: building its unit dictionary from the reference cuer's corpora
(``build``) and measuring a synthesis with the recognizer (``evaluate``). The synthesizer itself
(what both sides run) is ``codec.synth``.
"""
