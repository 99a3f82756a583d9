"""`cuecast mark embed-video` and `cuecast mark detect-video`: the video carrier.

Thin: arguments in, :mod:`codec.videomark` does the work, a line or JSON out.
"""

from __future__ import annotations

import argparse
import os

from codec import rng
from codec.errors import InputError
from codec.videomark import PAYLOAD_BYTES, embed_file, probe, reassemble, scan_file
from codec.videomark.io import default_repeat

from ..cli import Command
from ..cliutil import Progress, add_json, print_json


def _add_embed(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="programme to mark (MP4, MKV, TS, MOV)")
    p.add_argument("output", metavar="OUT", help="marked programme to write")
    p.add_argument("--payload", metavar="FILE", required=True,
                   help=f"bytes to carry, cut into {PAYLOAD_BYTES}-byte packets, one per frame (repeated over "
                        "the whole programme unless --once)")
    p.add_argument("--key", metavar="FILE", help="key file (default: the public test key)")
    p.add_argument("--once", action="store_true", help="carry the payload once; frames after it stay unmarked")
    p.add_argument("--repeat", type=int, metavar="N",
                   help="frames per packet (default 2 above 30 fps, so 50 → 25 fps conversion loses nothing; else 1)")
    p.add_argument("--preset", default="medium", help="x264/x265 preset of the re-encode (default: medium)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--crf", type=int, help="re-encode at this CRF instead of the input's bit rate")
    g.add_argument("--bitrate", metavar="RATE", help="re-encode at this video bit rate (e.g. 6M) instead of the input's")
    add_json(p)


def _run_embed(a: argparse.Namespace) -> int:
    key = rng.load_key(a.key)
    try:
        with open(a.payload, "rb") as f:
            data = f.read()
    except OSError as e:
        raise InputError(f"{a.payload}: cannot read the payload file ({e.strerror}); give a readable file") from None
    if a.repeat is not None and not 1 <= a.repeat <= 8:
        raise InputError(f"--repeat {a.repeat}: give 1 to 8 frames per packet")
    _check_paths(a.input, a.output)
    info = probe(a.input)
    enc = None
    if a.crf is not None or a.bitrate:
        from codec.videomark.io import ENCODERS
        name = ENCODERS.get(info.codec, "libx264")
        enc = ["-c:v:0", name] + (["-preset", a.preset] if name in ("libx264", "libx265") else [])
        enc += ["-crf", str(a.crf)] if a.crf is not None else ["-b:v:0", a.bitrate]
        if info.gop:
            enc += ["-g", str(info.gop)]
        enc += ["-pix_fmt", "yuv420p", "-color_range", "tv"]
    with Progress(info.n_frames, f"marking {os.path.basename(a.input)}") as pr:
        rep = embed_file(a.input, a.output, data, key=key, loop=not a.once, repeat=a.repeat,
                         encoder_args=enc, preset=a.preset, progress=pr.update)
    if a.json:
        print_json({"input": a.input, "output": a.output, "width": info.width, "height": info.height,
                    "fps": f"{info.fps_num}/{info.fps_den}", **rep.to_json()})
    else:
        rate = rep.duration_ms / 1000 / rep.wall_seconds if rep.wall_seconds else 0
        print(f"{a.output}: {rep.frames} frames, {rep.packets} packets, {rep.payload_bytes} payload bytes, "
              f"{rep.bitrate_bps / 1000:.1f} kbit/s capacity ({rep.repeat} frame(s) per packet), "
              f"{rate:.2f}x real time")
    return 0


#: output extensions of containers without a picture
AUDIO_ONLY = (".wav", ".mp3", ".aac", ".ac3", ".mp2", ".flac", ".ogg", ".m4a", ".mka", ".opus")


def _check_paths(src: str, out: str) -> None:
    """What would fail in ffmpeg, said before any work: a cut or odd-sized input, a bad OUT."""
    from pathlib import Path
    from codec import probe as media
    o = Path(out)
    if not o.resolve().parent.is_dir():
        raise InputError(f"{out}: the folder {o.resolve().parent} does not exist")
    if o.suffix.lower() in AUDIO_ONLY:
        raise InputError(f"{out}: a {o.suffix} file holds no picture; name the marked programme .mp4, .mkv, .ts or .mov")
    v = media.probe(src, scan=True).video_stream(0)          # a truncated file is refused here, by name
    if (v.width or 0) % 2 or (v.height or 0) % 2:
        raise InputError(f"{src}: its picture is {v.width}x{v.height}; the video carrier needs an even width "
                         f"and height — scale it to an even size first")


def _add_detect(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="programme to read")
    p.add_argument("--key", metavar="FILE", help="key file (default: the public test key)")
    p.add_argument("--out", metavar="FILE", help="write the payloads, in counter order and each once, to FILE")
    p.add_argument("--packets", action="store_true", help="list every packet (time, counter, confidence)")
    add_json(p)


def _run_detect(a: argparse.Namespace) -> int:
    key = rng.load_key(a.key)
    info = probe(a.input)
    packets, stats = [], {}
    with Progress(info.n_frames, f"reading {os.path.basename(a.input)}") as pr:
        for _i, p in scan_file(a.input, key, info, stats):
            if p is not None:
                packets.append(p)
            pr.update(1)
    frames = stats.get("frames", 0)
    payload = reassemble(packets)
    if a.out:
        try:
            with open(a.out, "wb") as f:
                f.write(payload)
        except OSError as e:
            raise InputError(f"{a.out}: cannot write the payload ({e.strerror})") from None
    distinct = len({p.counter for p in packets})
    conf = sum(p.confidence for p in packets) / len(packets) if packets else 0.0
    summary = {"input": a.input, "width": info.width, "height": info.height,
               "fps": f"{info.fps_num}/{info.fps_den}", "frames": frames, "packets": len(packets),
               "distinct_packets": distinct, "frames_with_packet_pct": round(100 * len(packets) / frames, 2) if frames else 0,
               "payload_bytes": len(payload), "mean_confidence": round(conf, 3),
               "expected_repeat": default_repeat(info.fps_num, info.fps_den)}
    if a.json:
        print_json({**summary, "packet_list": [p.to_json() for p in packets]})
    else:
        if a.packets:
            for p in packets:
                print(f"{p.time_ms / 1000:10.3f} s  frame {p.frame:6d}  counter {p.counter:5d}  "
                      f"{len(p.payload):2d} B  confidence {p.confidence:.2f}  byte errors {p.byte_errors:2d}  "
                      f"{p.payload.hex()}")
        print(f"{a.input}: {len(packets)} packets in {frames} frames ({distinct} distinct), "
              f"{len(payload)} payload bytes, mean confidence {conf:.2f}")
    return 0 if packets else 1


COMMANDS = [
    Command(name="mark embed-video", help="hide a payload in the luma of the top lines of a programme's picture",
            description=("Mark every frame of IN with the video carrier (32 payload bytes per packet, one packet\n"
                         "per frame, two frames per packet above 30 fps) and write OUT: the video re-encoded once\n"
                         "with the input's codec, bit rate and GOP unless --crf/--bitrate, audio and subtitles copied."),
            add_arguments=_add_embed, run=_run_embed, side="encoder"),
    Command(name="mark detect-video", help="read the video carrier's packets from a programme",
            description=("Read every frame of IN and print the packets found (exit status 1 when there is none).\n"
                         "--out writes the payload back, --json gives every packet with its time and confidence."),
            add_arguments=_add_detect, run=_run_detect, side="decoder"),
]
