"""The codec's error types: every failure a user can meet is one of these.

CuecastError is the root; the CLI turns it into a one-line message and an exit
status, never a traceback. Each error names where it happened (file, cue,
line or time) in its message.
"""


class CuecastError(Exception):
    """Base of every error cuecast reports to a user."""

    #: process exit status the CLI uses for this kind of error
    exit_status = 2


class InputError(CuecastError):
    """Input that cannot be read: a missing file, an unknown format, bad bytes."""


class SubtitleError(InputError):
    """A subtitle file that cannot be used at all."""


class MediaError(InputError):
    """Media that ffmpeg cannot read, or that lacks the stream asked for."""


class PhonemeError(CuecastError):
    """A phoneme outside the chart's inventory, or text that cannot be phonetized."""


class ModelError(CuecastError):
    """A missing, corrupt or incompatible model file."""


class StreamError(CuecastError):
    """A cuecast stream packet that cannot be parsed or fails its checks.

    ``field`` names what was refused, as ``docs/stream.md`` names it ("P first frame",
    "K time", "MAC", ...): the decoder counts its rejections by it. None: the packet's bytes
    (length, CRC, an arithmetic-coded payload that does not decode).
    """

    def __init__(self, message: str = "", field: str | None = None, at_ms: int | None = None):
        super().__init__(message)
        self.field = field
        #: the programme time it concerns, when it concerns one (the encoder names the cue there)
        self.at_ms = at_ms


class WatermarkError(CuecastError):
    """A watermark carrier failure (nothing to embed in, no capacity, bad key)."""
