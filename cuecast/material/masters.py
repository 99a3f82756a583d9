"""Programmes as broadcasters deliver their masters (test material): 5.1 and 7.1 sound with the
speech in the centre, one mono track per channel, several languages, E-AC-3, PCM in MXF or MOV.

    master("journal", folder, layout="5.1", codec="aac", container="mp4") -> Master(media, srt, ...)

The sound is a sample programme's (``cuecast.material.programmes``: espeak-ng voices over music):
the speech alone in the centre channel (a dialogue's two voices both there, as a mix engineer puts
them), the music bed spread over the front pair and, 6 dB down and delayed, the surrounds, its
bass under 120 Hz in the LFE. The picture is a plain test pattern (the audio carrier copies it).
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codec.media import ffmpeg_exe
from . import music as music_beds
from .programmes import PROGRAMMES, SAMPLE_RATE, SPEECH_RMS_DBFS, _level_curve, _speak, srt_text, subtitles

#: ffmpeg's channel order of the layouts written here
LAYOUTS = {"stereo": ("FL", "FR"), "5.1": ("FL", "FR", "FC", "LFE", "BL", "BR"),
           "5.1(side)": ("FL", "FR", "FC", "LFE", "SL", "SR"),
           "7.1": ("FL", "FR", "FC", "LFE", "BL", "BR", "SL", "SR")}


@dataclass(frozen=True)
class Master:
    media: Path
    srt: Path
    layout: str
    codec: str
    duration_ms: int


def channels(name: str, layout: str, sample_rate: int = SAMPLE_RATE) -> tuple[np.ndarray, list, object]:
    """The programme's sound in ``layout``: float32 (n, channels), its utterances, the programme."""
    from scipy.signal import butter, sosfilt
    p = PROGRAMMES[name]
    n = p.duration_ms * sample_rate // 1000
    utts = _speak(p.lines, sample_rate)
    bed = music_beds.music(p.duration_ms, sample_rate, p.bed_style, seed=p.seed).astype(np.float64)[:n]
    bed *= _level_curve(n, sample_rate, p.music, p.silence)[:, None]
    speech = np.zeros(n)
    target = 10 ** (SPEECH_RMS_DBFS / 20)
    for u in utts:
        if u.line.track:
            continue
        x = u.samples.astype(np.float64)
        loud = np.abs(x) > 1e-4
        x *= target / (np.sqrt(np.mean(x[loud] ** 2)) if loud.any() else 1.0)
        b = min(n, u.start_sample + len(x))
        speech[u.start_sample:b] += x[:b - u.start_sample]
    names = LAYOUTS[layout]
    out = np.zeros((n, len(names)))
    delay = int(0.015 * sample_rate)
    low = sosfilt(butter(4, 120, "low", fs=sample_rate, output="sos"), bed.mean(axis=1))
    for k, c in enumerate(names):
        if c in ("FL", "FR"):
            out[:, k] = bed[:, 0 if c == "FL" else 1] + (speech / np.sqrt(2) if layout == "stereo" else 0)
        elif c == "FC":
            out[:, k] = speech
        elif c == "LFE":
            out[:, k] = low
        else:                                    # surrounds: the bed 6 dB down, 15 ms late, sides swapped
            side = 1 if c in ("BL", "SL") else 0
            out[delay:, k] = 0.5 * bed[:-delay, side]
    for a, b in p.silence:
        out[a * sample_rate // 1000:b * sample_rate // 1000] = 0.0
    peak = np.max(np.abs(out))
    if peak > 0.89:
        out *= 0.89 / peak
    return out.astype(np.float32), utts, p


#: codec -> ffmpeg encoder options (a broadcast bit rate for the channels)
CODECS = {"aac": ["-c:a", "aac", "-b:a", "384k"], "eac3": ["-c:a", "eac3", "-b:a", "384k"],
          "ac3": ["-c:a", "ac3", "-b:a", "448k"], "pcm_s24le": ["-c:a", "pcm_s24le"],
          "pcm_s16le": ["-c:a", "pcm_s16le"]}
#: the picture each container takes (MXF holds MPEG-2 or DNxHD, not H.264)
PICTURE = {"mxf": ["-c:v", "mpeg2video", "-b:v", "4M"], "default": ["-c:v", "libx264", "-preset", "veryfast",
                                                                    "-b:v", "500k"]}


def master(name: str, folder: str | os.PathLike, layout: str = "5.1", codec: str = "aac", container: str = "mp4",
           mono_tracks: bool = False, languages: tuple[str, ...] = ("fra",), size: tuple[int, int] = (320, 180)
           ) -> Master:
    """Write programme NAME's master into FOLDER: one ``layout`` track per language (the French one with the
    speech, the others the bed alone, as an international sound would), or with ``mono_tracks`` one mono track per
    channel, each tagged with its channel (ffmpeg's ``FL``, ``FC``...) and titled so."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    x, utts, p = channels(name, layout)
    srt = folder / f"{name}.srt"
    srt.write_text(srt_text(subtitles(p, utts)), encoding="utf-8")
    tag = f"{name}-{layout.replace('(', '').replace(')', '')}-{codec}{'-mono' if mono_tracks else ''}"
    media = folder / f"{tag}.{container}"
    names = LAYOUTS[layout]
    with tempfile.TemporaryDirectory(prefix="cuecast-master-") as td:
        inputs, maps, meta = [], [], []
        raws = []
        if mono_tracks:
            for k, c in enumerate(names):
                raws.append((x[:, k:k + 1], "mono", c))
        else:
            for lang in languages:          # the French track has the speech; the others the international sound
                y = x if lang == "fra" else np.where(np.array([c == "FC" for c in names])[None, :], 0.0, x)
                raws.append((y, layout, lang))
        dur = p.duration_ms / 1000
        inputs += ["-f", "lavfi", "-i", f"testsrc2=size={size[0]}x{size[1]}:rate=25:duration={dur}"]
        for k, (y, lay, what) in enumerate(raws):
            raw = Path(td) / f"a{k}.f32"
            y.astype("<f4").tofile(raw)
            inputs += ["-f", "f32le", "-ar", str(SAMPLE_RATE), "-ch_layout", lay if lay != "mono" else what,
                       "-i", str(raw)]
            maps += ["-map", f"{k + 1}:a"]
            if mono_tracks:
                meta += [f"-metadata:s:a:{k}", f"title={what}", f"-metadata:s:a:{k}", "language=fra"]
            else:
                meta += [f"-metadata:s:a:{k}", f"language={what}"]
        vopts = PICTURE.get(container, PICTURE["default"])
        cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *inputs, "-map", "0:v", *maps,
               *vopts, *CODECS[codec], *meta, "-shortest", str(media)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"ffmpeg could not write the master {media}: {r.stderr.strip()[-500:]}")
    return Master(media, srt, layout, codec, p.duration_ms)


def downmix(src: str | os.PathLike, out: str | os.PathLike, bit_rate: str = "128k", track: int = 0) -> Path:
    """What a viewer's box plays: audio track ``track`` downmixed to stereo by ffmpeg's standard matrix
    (Lo = L + 0.707 C + 0.707 Ls, normalized), AAC at ``bit_rate``, the picture copied."""
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-i", os.fspath(src),
                    "-map", "0:v:0", "-map", f"0:a:{track}", "-c:v", "copy", "-c:a", "aac", "-b:a", bit_rate, "-ac", "2",
                    os.fspath(out)], check=True)
    return Path(out)
