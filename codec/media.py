"""Where ffmpeg is, and the few things both sides ask of it.

ffmpeg comes from imageio-ffmpeg (a static build inside the wheel); there is no
ffprobe, so probing uses PyAV.
"""

from __future__ import annotations

import subprocess
from functools import lru_cache

from .errors import MediaError


@lru_cache(maxsize=1)
def ffmpeg_exe() -> str:
    import imageio_ffmpeg
    return imageio_ffmpeg.get_ffmpeg_exe()


def run_ffmpeg(args: list[str], what: str, timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run ffmpeg quietly; on failure raise MediaError with ffmpeg's last lines and `what`."""
    cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", *args]
    try:
        r = subprocess.run(cmd, capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise MediaError(f"{what}: ffmpeg did not finish in {timeout:.0f} s") from None
    if r.returncode != 0:
        tail = r.stderr.decode("utf-8", "replace").strip().splitlines()[-3:]
        raise MediaError(f"{what}: ffmpeg failed: {' / '.join(tail) or 'exit status %d' % r.returncode}")
    return r
