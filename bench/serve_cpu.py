"""Where the daemon's passthrough path spends its CPU: `python -m bench serve --cpu`.

Each part of what the daemon does to a programme it passes through uncued is run alone, as fast as it
can, over the starvation soak's inputs (bench/serve_starved.py: 720p25 3.2 Mbit/s and 1080i25 8 Mbit/s,
12 s, audio and video carriers, MP2 sound), in this process, with the daemon's own classes and
settings; its CPU time (user+sys of the process, ``time.process_time``: codec threads included, what
other jobs on the machine do is not counted) per second of programme is the share of a core it needs.
Parts: the input reader's datagrams into the byte queue (with and without the TS continuity check),
demuxing (PyAV, through the session's file), decoding the sound and handing its blocks over, the audio
carrier's detection, the packets' copies, the output (MPEG-TS muxed and sent as UDP datagrams), and
the video decoded for the picture carrier (every picture, or the key frames only) with its detection.
CUECAST_BENCH_CPU_REPEAT (default 3): each part is run that many times, the least CPU kept.
Results: bench/results/serve_cpu.{md,json}.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from bench.serve_starved import INPUTS, SECONDS, _programme

DATAGRAM = 1316


@dataclass
class PartCpu:
    """One part's CPU over the programme."""
    part: str
    cpu_s: float                #: least CPU time (user+sys) of the repeats
    core_share: float           #: cpu_s per second of programme: the share of a core it needs live
    items: int                  #: what it handled (datagrams, packets, pictures, frames)


def _cpu(fn, repeat: int) -> tuple[float, int]:
    best, n = None, 0
    for _ in range(repeat):
        t = time.process_time()
        n = fn()
        d = time.process_time() - t
        best = d if best is None else min(best, d)
    return best, n


def _queue(data: bytes, check: bool) -> int:
    from decoder.serve import inputs
    q = inputs.ByteQueue()
    if not check:
        q.ts.feed = lambda b: None
    n = 0
    for i in range(0, len(data), DATAGRAM):
        q.put(data[i:i + DATAGRAM], float(i))
        n += 1
        if n % 64 == 0:                          # the demuxer takes them as they come
            while q.get(65536, 0.0):
                pass
    return n


def _session(data: bytes):
    """The daemon's Session over ``data``, its byte queue fed datagram by datagram as the demuxer reads
    (the queue holds at most 4 MB, as in the daemon), ended at the data's end."""
    from decoder.serve import inputs

    class Fed(inputs.Session):
        at = 0

        def read(self, n: int = 65536) -> bytes:
            while self.at < len(data) and self.q._size < 4 * 65536:
                self.q.put(data[self.at:self.at + DATAGRAM], float(self.at))
                self.at += DATAGRAM
            if self.at >= len(data):
                self.q.close()
            return super().read(n)
    q = inputs.ByteQueue()
    q.ts.feed = lambda b: None
    return Fed(q, 1500, threading.Event(), 300)


def _demux(data: bytes, audio: bool = False, copy: bool = False, writer=None) -> int:
    import av
    from decoder.serve.engine import ticks_of
    f = _session(data)
    c = av.open(f, format="mpegts", options={"probesize": "65536", "analyzeduration": "500000"}, timeout=None)
    v, a = c.streams.video[0], c.streams.audio[0]
    n = 0
    for pkt in c.demux(v, a):
        pts = ticks_of(pkt.pts, pkt.time_base)
        if pts is None:
            continue
        f.arrival_of(pkt.pos)
        n += 1
        if audio and pkt.stream.type == "audio":
            for fr in pkt.decode():
                x = fr.to_ndarray()
                x = x.T if fr.format.is_planar else x.reshape(-1, len(fr.layout.channels))
        if copy or writer is not None:
            q = av.Packet(bytes(pkt))
            q.is_keyframe = pkt.is_keyframe
            if writer is not None:
                writer.copy(q, "v" if pkt.stream.type == "video" else "a", pts, ticks_of(pkt.dts, pkt.time_base))
    c.close()
    return n


def _output(data: bytes) -> int:
    from decoder.serve.outputs import ProgrammeWriter, VideoSpec
    import av
    with av.open(_session(data), format="mpegts") as c:
        v, a = c.streams.video[0], c.streams.audio[0]
        spec = VideoSpec("h264", v.codec_context.width, v.codec_context.height, v.average_rate)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))                 # a receiver that reads nothing: the sends are what they cost
        w = ProgrammeWriter("udp", s.getsockname(), spec, a)
    n = _demux(data, writer=w)
    w.close()
    s.close()
    return n


def _audio_blocks(data: bytes):
    import av
    import numpy as np
    blocks, rate = [], 48000
    with av.open(_session(data), format="mpegts") as c:
        for fr in c.decode(audio=0):
            x = fr.to_ndarray()
            x = x.T if fr.format.is_planar else x.reshape(-1, len(fr.layout.channels))
            if x.dtype != np.float32:
                x = x.astype(np.float32) / (32768.0 if x.dtype == np.int16 else 1.0)
            blocks.append(x)
            rate = fr.sample_rate
    return blocks, rate


def _detect_audio(blocks, rate: int) -> int:
    from codec import rng
    from codec.audiomark import AudioModem
    modem = AudioModem(rate, rng.load_key(None))
    return sum(1 for _ in modem.detect_blocks(iter(blocks), chunk_frames=2))


def _video(data: bytes, keys_only: bool, carrier: bool, plane: bool = True) -> int:
    import av
    from decoder.serve.picture import luma_band
    from codec import rng
    from codec.errors import CuecastError
    from codec.videomark.modem import VideoModem
    with av.open(_session(data), format="mpegts") as c:
        v = c.streams.video[0]
        dec = av.CodecContext.create(v.codec_context.name, "r")
        if v.codec_context.extradata:
            dec.extradata = v.codec_context.extradata
        dec.thread_type = "SLICE"
        rate = v.average_rate
        modem, n = None, 0
        for pkt in c.demux(v):
            if pkt.pts is None or (keys_only and not pkt.is_keyframe):
                continue
            frames = dec.decode(pkt)
            if keys_only:
                frames += dec.decode(None)
                dec.flush_buffers()
            for fr in frames:
                n += 1
                if not carrier:
                    continue
                if modem is None:
                    try:
                        modem = VideoModem(fr.width, fr.height, rate.numerator, rate.denominator, rng.load_key(None))
                    except CuecastError:
                        modem = False
                if modem:
                    y = luma_band(fr, modem.band_lines + 2) if plane else fr.to_ndarray(format="gray")
                    modem.detect_frame(y[:modem.band_lines + 2])
    return n


def measure(ts: Path, repeat: int) -> list[PartCpu]:
    data = ts.read_bytes()
    data = data[:len(data) // 188 * 188]
    blocks, rate = _audio_blocks(data)
    parts = [
        ("input: datagrams into the byte queue, no continuity check", lambda: _queue(data, False)),
        ("input: datagrams into the byte queue, with the TS continuity check", lambda: _queue(data, True)),
        ("demux (PyAV, through the session's file)", lambda: _demux(data)),
        ("demux + the sound decoded, as blocks", lambda: _demux(data, audio=True)),
        ("demux + every packet copied", lambda: _demux(data, copy=True)),
        ("demux + the output: copied packets muxed to MPEG-TS, sent over UDP", lambda: _output(data)),
        ("the audio carrier's detection (AudioModem.detect_blocks)", lambda: _detect_audio(blocks, rate)),
        ("video: every picture decoded", lambda: _video(data, False, False)),
        ("video: every picture decoded + the carrier's detection, the picture converted to grey",
         lambda: _video(data, False, True, plane=False)),
        ("video: every picture decoded + the carrier's detection, the band from the luma plane",
         lambda: _video(data, False, True)),
        ("video: key frames only decoded + detection (the daemon in passthrough)", lambda: _video(data, True, True)),
    ]
    out = []
    for name, fn in parts:
        cpu, n = _cpu(fn, repeat)
        out.append(PartCpu(name, round(cpu, 3), round(cpu / SECONDS, 4), n))
        print(f"[serve --cpu] {ts.name}: {name}: {cpu:.2f} s CPU ({cpu / SECONDS:.3f} of a core)", flush=True)
    return out


def main(results_dir: Path) -> None:
    work = results_dir / "serve_starved_work"
    work.mkdir(parents=True, exist_ok=True)
    repeat = int(os.environ.get("CUECAST_BENCH_CPU_REPEAT", "3"))
    load = os.getloadavg()[0]
    rows = {}
    for name, size, rate, il in INPUTS:
        ts = _programme(work, size, rate, il)
        rows[name] = measure(ts, repeat)
    load = f"{load:.1f}–{os.getloadavg()[0]:.1f}"
    (results_dir / "serve_cpu.json").write_text(json.dumps(
        {"machine_load1": load, "seconds": SECONDS, "rows": {k: [asdict(p) for p in v] for k, v in rows.items()}},
        indent=1))
    names = list(rows)
    md = ["# cuecast serve: CPU of the passthrough path, part by part", "",
          f"`python -m bench serve --cpu` (load average {load}; CPU time per second of programme = share of a core)",
          "", "| part | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for i, p in enumerate(rows[names[0]]):
        md.append(f"| {p.part} | " + " | ".join(f"{rows[n][i].core_share:.3f}" for n in names) + " |")
    (results_dir / "serve_cpu.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
