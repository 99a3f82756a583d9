"""cuecast codec: everything the encoder and the decoder must agree on, byte for byte.

The LPC chart and key rules, the gestural score, the stream format, the
watermark modems and the virtual cuer (models, synthesizer, recognizer).
The encoder and the decoder import this package, never each other.
"""

__version__ = "0.1.0"
