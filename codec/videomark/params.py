"""The video carrier's parameters: everything embedder and detector must share.

The layout is defined on a nominal 1920×1080 grid and scales with the picture,
so a programme marked at 1080p is still read after it was scaled to 720p (and
back): symbol ``i`` of a row always covers the horizontal fraction
``[i/SYMBOLS_PER_ROW, (i+1)/SYMBOLS_PER_ROW)`` of the width, row ``r`` the
vertical fraction ``[r·ROW_LINES/1080, (r+1)·ROW_LINES/1080)`` of the height.

One frame carries one carrier packet (ATSC A/335 in spirit: binary symbols in
the luma of the top lines, a run-in, a threshold estimated per frame)::

    row 0: | run-in (16) | data symbols (224) |     each symbol: 1 bit,
    row 1: | run-in (16) | data symbols (224) |     LEVEL_0 or LEVEL_1 luma

    data bits (448) = one Reed–Solomon codeword RS(56, 40), keyed-whitened:
      version (1) | length (1) | counter (2, big endian) | payload (32) | CRC-32 (4)

The CRC-32 runs over a key-derived salt and the first 36 bytes, and the
whole codeword is XORed with a key-derived sequence, so a wrong key reads no
packet. Capacity: 32 payload bytes per frame (6.4 kbit/s at 25 fps).
"""

from __future__ import annotations

#: format version carried in the first byte (high nibble)
VERSION = 1

#: the nominal grid on which the layout is defined
NOMINAL_WIDTH = 1920
NOMINAL_HEIGHT = 1080

#: rows of symbols, stacked from the top line down
N_ROWS = 2
#: lines per row on the nominal 1080-line grid (scaled with the picture height)
ROW_LINES = 8
#: symbols per row across the full width (8 pixels each at 1920)
SYMBOLS_PER_ROW = 240
#: run-in symbols at the start of every row (a keyed, balanced 0/1 pattern)
RUNIN_SYMBOLS = 16
#: the embedder extends the last row down to a multiple of this many lines of
#: the picture it marks (at 720p the 10.67-line band becomes 16 lines), so no
#: 8×8 or 4×4 transform block of the codec straddles the band's last symbols
#: and the programme's picture; the detector still reads the nominal rows
EMBED_ALIGN_LINES = 8
#: luma levels of a 0 and a 1 (8-bit limited range: black and white)
LEVEL_0 = 16
LEVEL_1 = 235

#: the part of each symbol (and each row) the detector averages: its centre,
#: away from the edges that scaling and the codec smear
SAMPLE_FROM = 0.25
SAMPLE_TO = 0.75

#: Reed–Solomon parity bytes per codeword (corrects 8 byte errors or 16 erasures)
RS_NSYM = 16
DATA_SYMBOLS_PER_ROW = SYMBOLS_PER_ROW - RUNIN_SYMBOLS
CODEWORD_BYTES = N_ROWS * DATA_SYMBOLS_PER_ROW // 8          # 56
DATA_BYTES = CODEWORD_BYTES - RS_NSYM                         # 40
HEADER_BYTES = 4                                              # version, length, counter
CRC_BYTES = 4
PAYLOAD_BYTES = DATA_BYTES - HEADER_BYTES - CRC_BYTES         # 32

#: the detector gives up on a row whose run-in shows less contrast than this
#: (luma steps between the mean of its 1s and of its 0s)
MIN_CONTRAST = 40.0
#: ... or whose run-in has more than this many symbols on the wrong side of
#: the threshold
MAX_RUNIN_ERRORS = 2

#: what users call the carriers on the command line (encoder and decoder alike): ``band`` is this
#: carrier, the band of dashes in the top lines (for contribution links, where it may be seen)
CARRIER_NAMES = {"audio": "audio", "video": "video", "band": "video"}

#: named random streams (codec.rng) of the carrier
STREAM_RUNIN = "video-runin"
STREAM_WHITENING = "video-whitening"
STREAM_CRC_SALT = "video-crc-salt"

#: above this frame rate a packet is repeated over consecutive frames by
#: default (so 50 → 25 fps conversion, which drops every other frame, loses
#: nothing); the payload rate is then that of 25 or 30 fps
REPEAT_ABOVE_FPS = 30

#: the encode of a marked picture never runs below this many bits per pixel and frame, whatever the
#: input's own bit rate (2.07 Mbit/s at 1080p25, 0.92 at 720p25): a flat slate comes in at a few
#: kbit/s, and an encode that mirrored it starved the carrier (0 of 250 frames read). The carrier is
#: specified to survive a 2 Mbit/s 1080p encode after marking, so the marking encode is held to that
#: much at least; it is a target, not a fill: x264 spends on a slate only what the mark needs
MIN_BITS_PER_PIXEL = 0.04

#: the constants that are the format: a detector holding other values reads no packet of this one
#: (VERSION is carried in each packet's first byte; a change of any other is a new VERSION)
FORMAT = ("VERSION", "NOMINAL_WIDTH", "NOMINAL_HEIGHT", "N_ROWS", "ROW_LINES", "SYMBOLS_PER_ROW", "RUNIN_SYMBOLS",
          "LEVEL_0", "LEVEL_1", "RS_NSYM", "HEADER_BYTES", "CRC_BYTES", "STREAM_RUNIN", "STREAM_WHITENING",
          "STREAM_CRC_SALT")
#: what follows from FORMAT
DERIVED = ("DATA_SYMBOLS_PER_ROW", "CODEWORD_BYTES", "DATA_BYTES", "PAYLOAD_BYTES")
#: the embedder's and the detector's own settings: other values make and read the same packets
#: (how the band is aligned and encoded, how often a packet repeats, where and how strictly a row is read)
TUNING = ("EMBED_ALIGN_LINES", "SAMPLE_FROM", "SAMPLE_TO", "MIN_CONTRAST", "MAX_RUNIN_ERRORS", "REPEAT_ABOVE_FPS",
          "MIN_BITS_PER_PIXEL")

assert CODEWORD_BYTES * 8 == N_ROWS * DATA_SYMBOLS_PER_ROW
assert PAYLOAD_BYTES == 32


def band_lines(height: int) -> int:
    """Lines the nominal rows occupy at this picture height (rounded up): what the detector reads."""
    return -(-N_ROWS * ROW_LINES * height // NOMINAL_HEIGHT)


def embed_lines(height: int) -> int:
    """Lines the embedder replaces at this picture height: the band, aligned down to EMBED_ALIGN_LINES."""
    n = band_lines(height)
    return min(height, -(-n // EMBED_ALIGN_LINES) * EMBED_ALIGN_LINES)


def min_bit_rate(width: int, height: int, fps_num: int, fps_den: int = 1) -> int:
    """The lowest bit rate (bit/s) a marked picture of this size and rate is encoded at."""
    return int(MIN_BITS_PER_PIXEL * width * height * fps_num / fps_den)
