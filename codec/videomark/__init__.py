"""The video carrier: the parameter layer (and the key layer again) in the luma
of the top lines of the picture, in the spirit of ATSC A/335.

``VideoModem`` marks and reads one frame; ``embed_file``/``detect_file`` whole
files through ffmpeg. The layout and its constants are in ``params``.
"""

from .io import EmbedReport, VideoInfo, detect_file, embed_file, probe, reassemble, scan_file
from .modem import DetectedPacket, VideoModem
from .params import PAYLOAD_BYTES

__all__ = ["VideoModem", "DetectedPacket", "embed_file", "detect_file", "scan_file", "probe",
           "reassemble", "VideoInfo", "EmbedReport", "PAYLOAD_BYTES"]
