"""`cuecast mark embed|detect|capacity`: the audio watermark modem on WAV files."""

from __future__ import annotations

import argparse
import os

import numpy as np

from codec.errors import InputError, MediaError
from codec.rng import load_key

from ..cli import Command
from ..cliutil import Progress, add_json, print_json


def _read(path: str):
    import soundfile as sf
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file; give a WAV (or FLAC) file")
    try:
        info = sf.info(path)
        x, sr = sf.read(path, dtype="float32", always_2d=True)
    except Exception as e:  # libsndfile's own messages are clear enough
        raise MediaError(f"{path}: cannot read the audio ({e}); convert it to WAV first, e.g. "
                         f"ffmpeg -i {path} -c:a pcm_s16le out.wav") from None
    return x, sr, info.subtype


def _key(args) -> bytes:
    return load_key(args.key)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--key", metavar="FILE", help="key file (default: the public test key)")
    add_json(p)


def _embed_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN.wav")
    p.add_argument("output", metavar="OUT.wav")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--payload", metavar="FILE", help="bytes to carry (split over frames)")
    g.add_argument("--random-bits", metavar="N", type=int, help="carry N random bits (rounded up to bytes), "
                   "or 0 for as many as the audio holds")
    p.add_argument("--seed", type=int, default=0, help="seed of --random-bits (default 0)")
    p.add_argument("--no-beacons", action="store_true",
                   help="leave the slots that carry no payload unmarked (default: a beacon, a frame of zero "
                        "bytes, in each, so that a receiver locks from any start)")
    _add_common(p)


def _embed(args) -> int:
    from codec.audiomark import AudioModem
    import soundfile as sf
    from pathlib import Path
    from codec.mediawrite import same_file
    src, out = Path(args.input), Path(args.output)
    if same_file(src, out) or src.resolve() == out.resolve():
        raise InputError(f"{out}: is the input itself; the marked sound goes to another file")
    if not out.resolve().parent.is_dir():
        raise InputError(f"{out}: the folder {out.resolve().parent} does not exist")
    x, sr, subtype = _read(args.input)
    m = AudioModem(sr, _key(args))
    if args.payload:
        try:
            with open(args.payload, "rb") as f:
                data = f.read()
        except OSError as e:
            raise InputError(f"{args.payload}: cannot read the payload ({e.strerror})") from None
        if not data:
            raise InputError(f"{args.payload}: the payload file is empty")
    else:
        if args.random_bits < 0:
            raise InputError("--random-bits must be 0 or more")
        cap = m.capacity(x)
        n = -(-args.random_bits // 8) if args.random_bits else sum(cap.slot_bytes)
        data = np.random.default_rng(args.seed).bytes(n)
    with Progress(None, "embedding"):
        cap = m.capacity(x)
        placed, i = [], 0                   # the bytes cut to what each slot carries (its mode)
        for s, b in zip(cap.slot_starts, cap.slot_bytes):
            if b and i < len(data):
                placed.append((s, data[i:i + b]))
                i += b
        if i < len(data):
            raise InputError(f"{args.input}: its sound ({len(x) / sr:.1f} s) carries {sum(cap.slot_bytes)} bytes, "
                             f"not {len(data)}; give less payload (see `cuecast mark capacity`)")
        y = m.embed_frames(x, placed if args.no_beacons else m.with_beacons(cap, placed))
        starts, frames = [s for s, _ in placed], [f for _, f in placed]
    from codec.mediawrite import atomic_output
    try:
        with atomic_output(out) as part:      # OUT appears only when complete
            sf.write(str(part), y, sr, subtype=subtype if subtype in ("PCM_16", "PCM_24", "FLOAT") else "PCM_16",
                     format=(out.suffix.lstrip(".") or "wav").upper())
    except (MediaError, InputError):
        raise
    except Exception as e:
        raise MediaError(f"{args.output}: cannot write ({e}); name it .wav or .flac") from None
    res = {"input": args.input, "output": args.output, "sample_rate": sr, "bytes": len(data),
           "frames": [{"start_sample": s, "time_ms": s * 1000 // sr, "payload_hex": f.hex()}
                      for s, f in zip(starts, frames)],
           "payload_bps_while_carrying": round(m.params.payload_bps, 1),
           "capacity_mean_bps": round(cap.mean_bps, 1)}
    if args.json:
        print_json(res)
    else:
        print(f"{args.output}: {len(data)} bytes in {len(frames)} frames "
              f"({m.params.payload_bps:.0f} bit/s while carrying; the audio holds {cap.mean_bps:.0f} bit/s on average)")
    return 0


def _detect_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN.wav")
    _add_common(p)


def _detect(args) -> int:
    from codec.audiomark import AudioModem
    import soundfile as sf
    if not os.path.exists(args.input):
        raise InputError(f"{args.input}: no such file; give a WAV (or FLAC) file")
    try:
        f = sf.SoundFile(args.input)
    except Exception as e:
        raise MediaError(f"{args.input}: cannot read the audio ({e}); convert it to WAV first") from None
    sr = f.samplerate
    m = AudioModem(sr, _key(args))
    block = sr * 4
    found = []
    with f, Progress(f.frames / sr, "detecting", " s") as prog:
        def blocks():
            for b in f.blocks(blocksize=block, dtype="float32", always_2d=True):
                prog.update(len(b) / sr)
                yield b
        for fr in m.detect_blocks(blocks()):
            found.append(fr)
            if not args.json:
                print(f"{fr.start_sample / sr:9.3f} s  {fr.payload.hex() or '(beacon, no bytes)'}  "
                      f"sync {fr.sync_score:.3f}  error {fr.error_estimate:.3f}", flush=True)
    if args.json:
        print_json({"input": args.input, "sample_rate": sr, "frames": [fr.as_dict(sr) for fr in found],
                    "payload_hex": b"".join(fr.payload for fr in found).hex()})
    elif not found:
        print(f"{args.input}: no watermark frame found (unmarked, another key, or too damaged)")
    return 0 if found else 1


def _capacity_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN.wav")
    _add_common(p)


def _capacity(args) -> int:
    from codec.audiomark import AudioModem
    x, sr, _ = _read(args.input)
    m = AudioModem(sr, _key(args))
    with Progress(None, "analysing"):
        cap = m.capacity(x)
    if args.json:
        print_json(cap.as_dict())
    else:
        from collections import Counter
        modes = Counter(b for b in cap.slot_bytes if b)
        st = cap.stats_bps()
        print(f"{args.input}: {cap.mean_bps:.0f} bit/s on average (per second: min {st['min_bps']:.0f}, median "
              f"{st['median_bps']:.0f}); {sum(cap.usable)} of {len(cap.usable)} frames of "
              f"{cap.frame_samples * 1000 // sr} ms carry bytes ("
              + ", ".join(f"{n} x {b}" for b, n in sorted(modes.items(), reverse=True)) + ")")
        for a, b in cap.zero_stretches_ms():
            print(f"  nothing from {a / 1000:.2f} s to {b / 1000:.2f} s")
        print("  bit/s per second: " + " ".join(f"{v:.0f}" for v in cap.per_second_bps))
    return 0


COMMANDS = [
    Command(name="mark embed", help="hide bytes in a WAV file's sound (the audio watermark)",
            add_arguments=_embed_args, run=_embed, side="encoder",
            description="Hide bytes in IN.wav's sound and write OUT.wav. The payload is cut into frames of the "
                        "modem (one per 0.96 s slot: 28, 20, 12 or 6 bytes, as much as the slot's sound carries) "
                        "placed in the slots that can carry data (see `cuecast mark capacity`)."),
    Command(name="mark detect", help="find audio watermark frames in a WAV file",
            add_arguments=_detect_args, run=_detect, side="decoder",
            description="Find every watermark frame in IN.wav: its time, payload, sync score (1 = perfect, "
                        "0 = unmarked) and error estimate (share of raw bits the code corrected). "
                        "Slots that carry no payload hold beacons (frames of zero bytes) to lock on. "
                        "Exit status 1 when nothing is found."),
    Command(name="mark capacity", help="how many bits per second a WAV file's sound can carry",
            add_arguments=_capacity_args, run=_capacity, side="any",
            description="The capacity profile: bit/s for each second (min, median, mean), the bytes each frame "
                        "slot carries (its mode: 28, 20, 12 or 6 bytes, or nothing), the slots that carry nothing."),
]
