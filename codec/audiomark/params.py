"""The one set of parameters the embedder and the detector share.

``FORMAT`` names the fields that are the watermark format: change one and marks made
before can no longer be read (``strength_db`` and ``sync_strength_db`` with them: they set the
lattice step and the dithers the receiver decodes against). The others (``TUNING``) are the
embedder's and the receiver's own choices: where to mark, how hard to search, when a frame is
taken; changing one changes how much gets through, never how a frame is read. Time is in samples at ``sample_rate`` (the
modem's internal rate; programmes at other rates are resampled to it).

Layout (at 48 kHz):

    hop N = 512 samples (10.7 ms); MCLT frames of 2N with a sine window
    band = bins bin_lo .. bin_lo + n_bins - 1  (about 0.2 .. 4.3 kHz: above it
        AAC at 96 kbit/s leaves too little of the mark)
    one modem frame = frame_hops hops = 46 080 samples (0.96 s):
        in every hop: 1 sync bit on sync_bins bins (same bins, same spreading
        vector, a known +-1 word along the frame),
        data_bits_per_hop data bits, each on coefs_per_bit bins spread over
        the band (a permutation per hop);
        the data bits carry conv_encode(len8 | payload | CRC-32), scrambled,
        in a key-derived order; spare slots carry known filler bits.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import IntEnum, StrEnum

from .convcode import conv_code_size


class MaskMode(StrEnum):
    """How the embedder shapes the mark (``Params.mask_mode``; docs/audiomark.md)."""
    TEMPORAL = "temporal"    # fixed re S, lowered only before and after much quieter frames (pre-echo)
    TONAL = "tonal"          # also under the embedder's tonality-dependent threshold
    MODEL2 = "model2"        # every coefficient capped by the quality meter's model-2 threshold


class FrameFormat(IntEnum):
    """``Params.frame_format``: 1, one mode of 28 bytes; 2, the modes of ``Params.modes`` per slot."""
    ONE_MODE = 1
    MODES = 2


#: the fields that are the format: both sides must hold the same values
FORMAT = ("sample_rate", "hop", "bin_lo", "n_bins", "sync_bins", "coefs_per_bit", "tilt", "frame_hops",
          "analysis_bins", "strength_db", "sync_strength_db", "crc_bits", "len_bits", "frame_format", "modes")
#: the embedder's and the receiver's settings: any values make and read the same format
TUNING = ("mask_margin_db", "mask_mode", "tonal_sfm_db", "pre_rise_db", "silence_db", "min_active",
          "usable_share", "quiet_db", "beacon_threshold", "sync_threshold", "pilot_hops", "coarse_step",
          "mode_share", "hop_floor_db", "sparse_share", "speeds", "track_slots", "settle_passes", "settle_db",
          "track_threshold")


@dataclass(frozen=True)
class Params:
    sample_rate: int = 48000
    hop: int = 512
    bin_lo: int = 4
    n_bins: int = 88
    sync_bins: int = 8
    coefs_per_bit: int = 13
    tilt: float = 1.0             # spreading weights ~ (f / 1 kHz) ** -tilt
    frame_hops: int = 90
    analysis_bins: int = 160     # bins computed for the scale S (7.5 kHz)
    # strength: mark energy per coefficient relative to the local spread energy S
    # (both sides normalise by S); the embedder lowers it where the masking
    # threshold M is below strength + mask_margin (weights, receiver-blind)
    strength_db: float = -17.0
    sync_strength_db: float = -17.0
    # "model2" mode: how far above the meter's threshold a coefficient may go (dB); 0 = masked by
    # construction (and lost to AAC 96k), see docs/audiomark.md for the trade-off
    mask_margin_db: float = 0.0
    # "temporal": the strength is fixed re S and lowered only where the next or
    # previous frame is much quieter (pre-echo); "tonal": also kept under the
    # embedder's tonality-dependent threshold (quieter, far less capacity)
    # "temporal" (default, measured to meet the loss targets); "model2": every coefficient capped by
    # the meter's own model-2 threshold (psycho.MarkBudget, + mask_margin_db), each bit moved with
    # the least energy under the caps (the trade-off in docs/audiomark.md)
    mask_mode: str = MaskMode.TEMPORAL
    tonal_sfm_db: float = -30.0   # local flatness taken as fully tonal (shaping model, "tonal" mode)
    pre_rise_db: float = 10.0
    # no mark where the host's local power per bin is below this (dB re the
    # per-bin power of full-scale white noise): "nothing added to silence"
    silence_db: float = -85.0
    # "model2": a bit whose caps allow a move of g (sum |u| W) reaches its lattice point for a
    # share min(1, 2g / delta) of hosts; other modes: a bit whose spreading energy on active
    # (weighted) bins is e is moved min(1, e / min_active) of the way; a frame is usable
    # if that share, averaged over its bits, reaches usable_share
    min_active: float = 0.5
    usable_share: float = 0.95      # "model2" points use 0.6
    # and only if the quietest fifth of it (107 ms blocks) reaches this band level (dBFS, 0.2-4.3 kHz):
    # the embedder's rule for "quiet passages carry nothing" (programmes at -23 LUFS)
    quiet_db: float = -49.0
    # beacons: frames of zero bytes in the slots that carry no payload (AudioModem.with_beacons);
    # a frame whose CRC fails is taken for a beacon when its raw soft bits agree with the beacon's
    # known bits by this much on average (unmarked audio: 0 +- 0.025)
    beacon_threshold: float = 0.25
    # detection: normalised sync score (mean soft value along the sync word)
    sync_threshold: float = 0.30
    pilot_hops: int = 3           # data reliability from the sync bits of +-3 hops
    coarse_step: int = 128       # search: transforms every 128 samples, interpolated between
    crc_bits: int = 32
    len_bits: int = 8
    # frame format: 1 = one mode (28 bytes), the slot used only when nearly every bit can be moved
    # and its quietest fifth is loud enough; 2 = the modes below, chosen per slot from what its host
    # carries, the receiver told by the keyed CRC of each mode (docs/audiomark.md, Format 2)
    frame_format: int = 2
    #: payload bytes of each frame mode; mode 0 is format 1's frame, bit for bit; the others put
    #: fewer bytes into the same raw bits, every coded bit repeated (1.3x, 2x, 3x the energy a bit)
    modes: tuple[int, ...] = (28, 20, 12, 6)
    #: a slot carries a mode when its coded bits, each counted by the best of its copies (how far
    #: its move reaches), reach this share on average
    mode_share: float = 0.80
    #: format 2: no mark in a hop whose band power is below this (dBFS, 0.2-4.3 kHz: room tone,
    #: dither), and the receiver erases the bits of such hops
    hop_floor_db: float = -70.0
    #: format 2: a slot where the nominal mark would be louder than the host's own energy in at least
    #: these shares of the band's coefficients (sparse, tonal hosts) carries a mode one more robust for
    #: each share reached
    sparse_share: tuple[float, ...] = (0.05, 0.07)
    #: playback speeds the detector tries where it finds nothing at the speed it last found frames at
    #: (decoder only: the embedder always marks at 1.0); 25/24 is film shown at 25 fps
    speeds: tuple[float, ...] = (1.0, 25 / 24)
    #: format 2: after a frame is found, the next slots are decoded at their expected starts (the grid)
    #: even where the sync search finds no peak, for this many slots without a frame; their exact sync
    #: score must reach track_threshold (the search's sync_threshold applies too)
    track_slots: int = 16
    #: format 2: the bits moved again this many times with the scale S re-estimated on the marked sound
    settle_passes: int = 2
    settle_db: float = 1.0
    track_threshold: float = 0.30
    #: format 2: a coefficient's change is at most this many times the nominal amplitude
    #: (strength_db re S, tilted); each bit's move is water-filled under these caps (``modem._move``)

    @property
    def data_bits_per_hop(self) -> int:
        return (self.n_bins - self.sync_bins) // self.coefs_per_bit

    @property
    def raw_bits(self) -> int:
        return self.frame_hops * self.data_bits_per_hop

    @property
    def payload_bytes(self) -> int:
        info = self.raw_bits // 2 - 6
        return (info - self.len_bits - self.crc_bits) // 8

    @property
    def info_bits(self) -> int:
        return self.len_bits + 8 * self.payload_bytes + self.crc_bits

    @property
    def coded_bits(self) -> int:
        return conv_code_size(self.info_bits)

    @property
    def frame_samples(self) -> int:
        return self.frame_hops * self.hop

    @property
    def payload_bps(self) -> float:
        """Payload bit/s of a frame slot that can carry data."""
        return 8 * self.payload_bytes * self.sample_rate / self.frame_samples

    def mode_len_bits(self, m: int) -> int:
        """Bits of a mode-m frame's length field (format 1's 8 for mode 0)."""
        return self.len_bits if m == 0 else int(self.modes[m]).bit_length()

    def mode_info_bits(self, m: int) -> int:
        return self.mode_len_bits(m) + 8 * self.modes[m] + self.crc_bits

    def mode_coded_bits(self, m: int) -> int:
        return conv_code_size(self.mode_info_bits(m))

    @property
    def n_modes(self) -> int:
        return len(self.modes) if self.frame_format >= 2 else 1

    def format(self) -> dict:
        """The format's fields and values (``FORMAT``): two Params with the same read each other's marks."""
        return {f: getattr(self, f) for f in FORMAT}

    def check(self) -> None:
        try:
            MaskMode(self.mask_mode)
        except ValueError:
            raise ValueError(f"mask_mode {self.mask_mode!r}: one of {', '.join(m.value for m in MaskMode)}") from None
        try:
            FrameFormat(self.frame_format)
        except ValueError:
            raise ValueError(f"frame_format {self.frame_format!r}: one of "
                             f"{', '.join(str(int(f)) for f in FrameFormat)}") from None
        if set(FORMAT) | set(TUNING) != {f.name for f in fields(self)} or set(FORMAT) & set(TUNING):
            raise ValueError("internal: every Params field is either FORMAT or TUNING")
        if self.payload_bytes < 1 or self.payload_bytes > 255:
            raise ValueError(f"Params give {self.payload_bytes} payload bytes per frame; need 1..255")
        if self.coded_bits > self.raw_bits:
            raise ValueError("coded frame does not fit the raw bits")
        if self.modes[0] != self.payload_bytes or any(self.mode_coded_bits(m) > self.raw_bits
                                                      for m in range(len(self.modes))):
            raise ValueError("mode 0 is the frame of payload_bytes, and every mode fits the raw bits")
        if self.sample_rate % 100 or self.hop % self.coarse_step:
            raise ValueError("hop must be a multiple of coarse_step")
