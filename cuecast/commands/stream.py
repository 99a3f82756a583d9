"""`cuecast stream pack|unpack|stats`: the cue stream of a score, and back."""

from __future__ import annotations

import argparse
import json
import pathlib

from codec import rng
from codec.errors import InputError
from codec.score import Score
from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, check_output, print_json


def _stream_args(p: argparse.ArgumentParser) -> None:
    from codec.stream import scheduler
    d = scheduler.StreamConfig()
    p.add_argument("--window-ms", type=int, default=d.window_ms, help=f"K window length (default {d.window_ms})")
    p.add_argument("--lookahead-ms", type=int, default=d.lookahead_ms,
                   help=f"data for time t is sent by t minus this (default {d.lookahead_ms})")
    p.add_argument("--fec-k", type=int, default=d.fec_k, help=f"data packets per FEC group (default {d.fec_k})")
    p.add_argument("--fec-m", type=int, default=d.fec_m, help=f"parity packets per group, 0 for none (default {d.fec_m})")
    p.add_argument("--interleave", type=int, default=d.interleave, help="FEC groups sent interleaved (default 1)")
    p.add_argument("--repair-lead-ms", type=int, default=None,
                   help="send each FEC group whole (data and parity) by its first window's time minus this, so "
                        "that every repair is in time for a live decoder; needs --lookahead-ms of about the "
                        "group's span (default: parity after its group, repairs for recordings)")
    p.add_argument("--repeat-lead-ms", type=int, default=None,
                   help="send every K packet a second time, due this long before its window: data for now for a "
                        "decoder that tunes in, and an in-time repair (costs the K layer's rate again; "
                        "default: once)")
    p.add_argument("--parity-after-group", action="store_true",
                   help="send parity right after its group (format version 1's first schedule) instead of "
                        "spread over the next group")
    p.add_argument("--rate", type=float, default=400.0, help="carrier capacity in bit/s for the schedule (default 400)")
    p.add_argument("--key", help="key file: authenticate packet groups with a MAC (omit: no MAC)")


def _config(a):
    from codec.stream import scheduler
    if not (1 <= a.fec_k <= 32) or not (0 <= a.fec_m <= 8) or a.window_ms < 100 or a.interleave < 1:
        raise InputError("--fec-k must be 1..32, --fec-m 0..8, --window-ms at least 100, --interleave at least 1")
    for name, v in (("--repair-lead-ms", a.repair_lead_ms), ("--repeat-lead-ms", a.repeat_lead_ms)):
        if v is not None and not -a.window_ms <= v <= a.lookahead_ms:
            raise InputError(f"{name} {v}: give 0 (due at the window's time) up to --lookahead-ms "
                             f"({a.lookahead_ms}); negative values, down to minus the window, arrive inside it")
    return scheduler.StreamConfig(a.window_ms, a.lookahead_ms, a.fec_k, a.fec_m, a.interleave,
                                  rng.load_key(a.key) if a.key else None, repair_lead_ms=a.repair_lead_ms,
                                  repeat_lead_ms=a.repeat_lead_ms, parity_spread=not a.parity_after_group)


def _pack_args(p):
    p.add_argument("score", help="gestural score (JSON, from `cuecast score`)")
    p.add_argument("-o", "--output", required=True, help="stream file to write (.cs: packets back to back)")
    p.add_argument("--with-p", action="store_true",
                   help="add the P layer: the synthesizer's parameter track for the score (codec.synth)")
    p.add_argument("--track", help="add the P layer from this track instead (.npz with 'params' (frames, 29), "
                   "'fps'; e.g. fitted to a human interpreter's motion capture)")
    _stream_args(p)
    add_json(p)


def _pack(a) -> int:
    from codec.stream import packet, scheduler
    check_output(a.output, "stream")
    score = Score.load(a.score)
    cfg = _config(a)
    track, pcfg = None, None
    if a.track:
        track, fps = _load_track(a.track)
        pcfg = _pcfg(fps, source=1)
    elif a.with_p:
        track, fps = _synthesize(score), 120
        pcfg = _pcfg(fps)
    with Progress(None, "packing"):
        outs = scheduler.build_all(score, track, cfg, pcfg, a.rate)
    data = scheduler.to_bytes(outs)
    out = pathlib.Path(a.output)
    tmp = out.with_name(out.name + ".part")
    try:
        tmp.write_bytes(data)
        tmp.replace(out)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise InputError(f"{out}: cannot write the stream ({e.strerror})") from None
    dur = max(1, score.duration_ms) / 1000
    res = {"output": str(out), "packets": len(outs), "bytes": len(data),
           "k_packets": sum(o.pkt.ptype == packet.T_K and not o.repeat for o in outs),
           "k_copies": sum(o.repeat for o in outs),
           "p_packets": sum(o.pkt.ptype == packet.T_P for o in outs),
           "parity_packets": sum(o.pkt.ptype == packet.T_PARITY for o in outs),
           "bits_per_s": 8 * len(data) / dur, "late_packets": sum(o.late for o in outs)}
    if a.json:
        print_json(res)
    else:
        print(f"{out}: {res['packets']} packets, {res['bytes']} bytes, {res['bits_per_s']:.0f} bit/s on air, "
              f"{res['late_packets']} late at {a.rate:g} bit/s")
    return 0


def _unpack_args(p):
    p.add_argument("stream", help="stream file (.cs)")
    p.add_argument("-o", "--output", help="write the decoded score here (JSON)")
    p.add_argument("--key", help="key file: check the packet groups' MAC")
    p.add_argument("--require-mac", action="store_true", help="drop packets whose group's MAC does not verify")
    p.add_argument("--track-out", help="write the P layer's decoded track here (.npz: params, fps)")
    add_json(p)


def _unpack(a) -> int:
    from codec.stream import reassembly
    check_output(a.output, "score")
    check_output(a.track_out, "track")
    try:
        data = pathlib.Path(a.stream).read_bytes()
    except OSError as e:
        raise InputError(f"{a.stream}: cannot read the stream ({e.strerror})") from None
    r = reassembly.Reassembler(rng.load_key(a.key) if a.key else None, a.require_mac)
    r.push_stream(data)
    got = r.report.to_json()
    if not got["good"] and not got["repaired"]:
        from codec.errors import StreamError
        raise StreamError(f"{a.stream}: not one cuecast packet in its {len(data)} bytes "
                          f"({got['damaged']} damaged run(s)): not a stream from `cuecast stream pack`, or "
                          f"damaged throughout — a marked programme is read with `cuecast decode`")
    score = r.score()
    if a.output:
        score.save(a.output)
    if a.track_out:
        import numpy as np
        tr = r.p_track()
        if not tr.windows:
            raise InputError(f"{a.stream}: {_no_p_layer(r)}")
        np.savez(a.track_out, params=tr.params, fps=tr.fps)
    rep = r.report.to_json()
    if a.json:
        print_json({"report": rep, "score": score.to_json()})
    else:
        print(f"{a.stream}: {rep['good']} packets good, {rep['repaired']} repaired, {rep['lost']} lost, "
              f"{rep['damaged']} damaged; {len(score.phonemes)} phonemes, {len(score.keys)} keys"
              + (f"; MAC: {rep['mac_ok']} groups ok, {rep['mac_failed']} failed, {rep['mac_unverified']} "
                 f"unverifiable" if a.key else "")
              + (f"; {rep['mac_rejected']} packets refused for want of a valid MAC (not lost: there, and "
                 f"not the broadcaster's)" if rep["mac_rejected"] else "")
              + ("; refused: " + ", ".join(f"{k} {v}" for k, v in rep["rejections"].items() if k != "MAC")
                 if any(k != "MAC" for k in rep["rejections"]) else ""))
        if not a.output:
            print("(give -o score.json to keep the score, or --json to print it)")
    return 0


def _no_p_layer(r) -> str:
    """Why --track-out has nothing to write: no P packet, or every one refused (and by what)."""
    from codec.stream import packet
    held = r.held(packet.T_P)
    if not held:
        return "no P layer in this stream (pack it with --with-p or --track)"
    mac = len(r.mac_rejected(packet.T_P))
    why = {k: v for k, v in r.report.rejections.items() if k.startswith("P ")}
    if mac:
        why["MAC"] = mac
    shown = ", ".join(f"{k}: {v}" for k, v in why.items())
    advice = (" — with --require-mac, give the broadcaster's key (--key): their MAC does not verify with this one"
              if mac else "")
    return f"the P layer's {held} packet(s) were all refused ({shown}){advice}; no track written"


def _load_track(path):
    import numpy as np
    try:
        z = np.load(path)
        return np.asarray(z["params"], float), int(z["fps"])
    except (OSError, KeyError, ValueError) as e:
        raise InputError(f"{path}: not a parameter track (.npz with params (frames, 29) and fps): {e}") from None


def _pcfg(fps: int, source: int = 0):
    """The default P settings, the window scaled from 120 Hz."""
    from codec.stream import player
    d = player.PConfig()
    return player.PConfig(fps=fps, window_frames=max(8, d.window_frames * fps // 120), source=source)


def _synthesize(score):
    try:
        from codec.cuer import models
        from codec.synth import Synthesizer
        m = models.load()
    except Exception as e:
        raise InputError(f"the P layer needs the cuer models and the synthesizer ({e}); run `make models`") from None
    with Progress(None, "synthesizing"):
        return Synthesizer(m).synthesize(score, fps=120).params


def _stats_args(p):
    p.add_argument("score", help="gestural score (JSON)")
    p.add_argument("--track", help="model-parameter track (.npz with 'params' (frames, 29) and 'fps') for the P layer")
    from codec.stream.player import DEFAULT_QUALITY, N_QUALITY
    p.add_argument("--quality", type=int, default=DEFAULT_QUALITY,
                   help=f"P quantizer step, 2^(1/8) apart (0 finest .. {N_QUALITY - 1} coarsest; default "
                        f"{DEFAULT_QUALITY}: about 1 mm of marker error under 2 kbit/s)")
    add_json(p)


def _stats(a) -> int:
    from codec.score import syllables_per_second
    from codec.stream import klayer, player
    score = Score.load(a.score)
    wins = klayer.split_score(score)
    bits = sum(8 * len(klayer.encode(w)) for w in wins)
    dur = max(1, score.duration_ms) / 1000
    res = {"k_bits_per_s": bits / dur, "syllables_per_s": syllables_per_second(score),
           "p_bits_per_s": None, "p_mae_mm": None}
    if a.track:
        x, fps = _load_track(a.track)
        res["p_track"] = a.track
    else:
        fps = 120
        x = _synthesize(score)          # the synthesizer's track for this score (what the P layer carries)
        res["p_track"] = "codec.synth at 120 fps"
    dist, unit = player.default_distortion()
    cfg = player.PConfig(fps=fps, window_frames=max(8, 96 * fps // 120), quality=a.quality,
                         model_version=1 if unit == "mm" else 0)
    with Progress(None, "P layer"):
        rate, err = player.measure(x, cfg, dist)
    res["p_bits_per_s"] = rate
    if unit == "mm":
        res["p_mae_mm"] = err
    else:
        res["p_mean_abs_param_error"] = err
        res["note"] = "no cuer model installed (codec.cuer.models): P distortion in parameter units, not mm"
    if a.json:
        print_json(res)
    else:
        print(json.dumps(res, indent=1))
    return 0


COMMANDS = [
    Command("stream pack", "score -> cue stream file (K layer packets with CRC, FEC, optional MAC)",
            _pack_args, _pack, side="encoder"),
    Command("stream unpack", "cue stream file -> score, with a report of packets good/repaired/lost",
            _unpack_args, _unpack, side="decoder"),
    Command("stream stats", "bit rates of a score's K layer (and of a parameter track's P layer)",
            _stats_args, _stats, side="any"),
]
