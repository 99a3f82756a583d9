"""`cuecast encode`: mark a programme with the Cued Speech of its subtitles.

    cuecast encode PROGRAMME --subs FILE -o OUT [--carriers audio,video] [--timing gibert2005|attina]
                   [--key FILE] [--allow-undelivered] [--json]

The broadcaster's side: subtitles -> phonemes and keys -> timing aligned on
the programme's own sound -> (with the video carrier) the synthesized cuer's
parameters -> the cue stream -> hidden in the audio (key layer) and, with
--carriers audio,video, in the top lines of the picture (parameter layer and
the key layer again). Only the marked streams are re-encoded, with the
input's settings; everything else is copied. The input is never modified and
OUT appears only when it is complete.

Exit status: 0 when every cue is on air before it starts; 4 (UNDELIVERED)
when the carriers could not deliver the key layer of some cues before their
first gesture (OUT is written, but those cues would go to air uncued: the
cues and their times are named on stderr and in --json's
``cues_undelivered`` / ``cues_undelivered_detail``), unless
--allow-undelivered is given; 2 for an error (nothing written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cuecast.cli import Command
from cuecast.cliutil import StageBar, add_json, check_output, print_json

#: exit status of `cuecast encode` when some cues could not be delivered before they start (OUT is written)
UNDELIVERED = 4


#: the presets of x264 and x265, fastest first
X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow",
                "placebo")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from codec.score import DEFAULT_TIMING, TIMINGS
    from encoder import vad
    from codec.stream.scheduler import StreamConfig
    from encoder.pipeline import WINDOW_MS
    d = StreamConfig()
    p.add_argument("programme", metavar="PROGRAMME", help="the programme (MP4, MKV, MPEG-TS, MOV ...)")
    p.add_argument("--subs", metavar="FILE",
                   help="its subtitles: SRT, WebVTT, EBU STL, TTML (EBU-TT, EBU-TT-D, IMSC), SCC, ASS/SSA or "
                        "MicroDVD, found from the file's bytes; omit to use the programme's own subtitle track")
    p.add_argument("--encoding", metavar="NAME",
                   help="the subtitle file's encoding, when detection gets it wrong (e.g. cp1252)")
    p.add_argument("--subtitle-track", type=int, default=0, metavar="N",
                   help="without --subs: which subtitle track of the programme (default 0, the first)")
    p.add_argument("--teletext-page", type=int, default=888, metavar="PAGE",
                   help="without --subs, for a DVB teletext track: the page the subtitles are on (default 888)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="the marked programme to write")
    p.add_argument("--carriers", default=None, metavar="LIST",
                   help="audio (the key layer in the sound; the picture is copied) or band (also the "
                        "parameter layer and the key layer again in a band of dashes in the picture's top "
                        "lines, visible: for contribution links; audio,video is the same) (default audio; "
                        "band with --capture)")
    p.add_argument("--capture", metavar="FILE.c3d",
                   help="a motion capture of the interpreter cueing the programme (C3D, any rate): the cuer's "
                        "motion (fitted by the hand and face models, in the parameter layer) and the keys "
                        "(recognized from it, checked against the subtitles' where there are any)")
    p.add_argument("--capture-names", metavar="TSV",
                   help="the capture's marker names <TAB> cuecast's (hand:index_tip, face:chin...), when its "
                        "labels are neither cuecast's nor SUBJECT:<cuecast marker>")
    p.add_argument("--capture-start-ms", type=int, default=0, metavar="MS",
                   help="the programme time of the capture's first frame (default 0)")
    p.add_argument("--timing", choices=TIMINGS, default=DEFAULT_TIMING,
                   help="phasing of hand and sound: Table II of Gibert et al. 2005 (default) or Attina")
    p.add_argument("--score", metavar="score.json", help="also write the gestural score that was sent (JSON)")
    p.add_argument("--key", metavar="FILE", help="the broadcaster's key file (default: the public test key)")
    p.add_argument("--mac", action="store_true",
                   help="authenticate the cue stream's packet groups with a MAC keyed by --key (8 bytes a group "
                        "in each parity packet, about 10 bit/s): a decoder with --require-mac then refuses any "
                        "packet that is not this broadcaster's (default: no MAC)")
    p.add_argument("--audio-track", type=int, default=None, metavar="N",
                   help="audio track to time on and mark (default: the one tagged in the subtitles' language, "
                        "else French; the centre's track of a master with one mono track per channel; else 0)")
    p.add_argument("--video-preset", default=None, metavar="PRESET",
                   help="x264/x265 preset for the marked picture (default: the encoder's medium; "
                        "veryfast is 3-4x quicker)")
    p.add_argument("--window-ms", type=int, default=WINDOW_MS,
                   help=f"key-layer window per packet (default {WINDOW_MS}; longer costs fewer bits)")
    p.add_argument("--fixed-stream", action="store_true",
                   help="keep --window-ms and --fec-m even when the audio carrier cannot deliver every key "
                        "window in time (default: try longer windows and less parity first)")
    p.add_argument("--lookahead-ms", type=int, default=d.lookahead_ms,
                   help=f"data for time t is on air by t minus this (default {d.lookahead_ms})")
    p.add_argument("--fec-m", type=int, default=d.fec_m, help=f"parity packets per 8 (default {d.fec_m})")
    p.add_argument("--allow-undelivered", action="store_true",
                   help=f"exit 0 even when some cues cannot be delivered before they start (default: exit "
                        f"{UNDELIVERED}, naming them: the programme would go to air partly uncued)")
    p.add_argument("--vad", choices=tuple(vad.BACKENDS), default=None,
                   help=f"voice activity detector for the alignment (default: {vad.DEFAULT})")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from codec import rng
    from codec.errors import InputError
    from codec.stream.scheduler import StreamConfig
    from codec.mediawrite import VideoSettings
    from encoder.pipeline import EncodeOptions, encode, parse_carriers

    carriers = parse_carriers(args.carriers or ("audio,band" if args.capture else "audio"))
    if args.video_preset is not None and args.video_preset not in X264_PRESETS:
        raise InputError(f"--video-preset {args.video_preset}: give one of {', '.join(X264_PRESETS)}")
    if not 100 <= args.teletext_page <= 899:
        raise InputError(f"--teletext-page {args.teletext_page}: a teletext page is 100..899 (888 for subtitles)")
    if not 0 <= args.fec_m <= 8 or args.lookahead_ms < 0 or not 100 <= args.window_ms <= 10000:
        raise InputError("--fec-m must be 0..8, --lookahead-ms at least 0, --window-ms 100..10000")
    out = Path(args.output)
    check_output(out, "marked programme")
    check_output(args.score, "score")
    key = rng.load_key(args.key)
    opts = EncodeOptions(
        carriers=carriers, timing=args.timing, key=key,
        stream=StreamConfig(window_ms=args.window_ms, lookahead_ms=args.lookahead_ms, fec_m=args.fec_m,
                            mac_key=key if args.mac else None),
        adapt=not args.fixed_stream, audio_stream=args.audio_track, subtitle_stream=args.subtitle_track, vad=args.vad,
        teletext_page=args.teletext_page, capture=args.capture, capture_names=args.capture_names,
        capture_start_ms=args.capture_start_ms,
        subtitle_encoding=args.encoding,
        video_settings=VideoSettings(preset=args.video_preset) if args.video_preset else None)
    opts.check()
    bar = StageBar()
    try:
        report, score = encode(args.programme, out, args.subs, opts, progress=bar)
    finally:
        bar.close()
    if args.score:
        try:
            score.save(args.score)
        except OSError as e:
            raise InputError(f"{args.score}: cannot write the score ({e.strerror})") from None
    js = report.to_json()
    bad = js["cues_undelivered_detail"]
    status = UNDELIVERED if bad and not args.allow_undelivered else 0
    if args.json:
        print_json(js)
        if status:
            print(_undelivered_message(out, bad, js), file=sys.stderr)
        return status
    for w in report.warnings:
        print(f"warning: {w}", file=sys.stderr)
    a, v = report.audio.to_json(), report.video.to_json() if report.video is not None else None
    print(f"{out}: {report.cues} cues, {report.speech_keys} keys; audio carrier "
          f"{a['K']['bits_per_s']:.0f} of {a['capacity_bps']:.0f} bit/s (key layer)"
          + (f"; video carrier {v['P']['bits_per_s']:.0f} bit/s (parameters) "
             f"+ {v['K']['bits_per_s']:.0f} (keys)" if v is not None else "")
          + f"; {report.seconds['total']:.1f} s ({report.x_realtime}x real time)")
    if bad:
        print(_undelivered_message(out, bad, js, allowed=args.allow_undelivered), file=sys.stderr)
    return status


def _undelivered_message(out, bad: list[dict], report: dict, allowed: bool = False) -> str:
    """Every undelivered cue, by number and time, and what to do."""
    from encoder.subtitles import fmt_ms
    lines = [f"{'warning' if allowed else 'error'}: {len(bad)} of {report['cues']} cues cannot be delivered "
             f"before they start; {out} would go to air with them uncued:"]
    for c in bad:
        text = c["text"].replace("\n", " / ")
        lines.append(f"  cue {c['index']}  {fmt_ms(c['start_ms'])} --> {fmt_ms(c['end_ms'])}  "
                     f"{text[:60]}")
    if "advice" in report:
        lines.append(f"  ({report['advice']})")
    if not allowed:
        lines.append(f"  {out} is written; exit status {UNDELIVERED}. Give --allow-undelivered to accept it.")
    return "\n".join(lines)

COMMANDS = [Command(name="encode", help="mark a programme with the Cued Speech of its subtitles",
                    description=__doc__, add_arguments=add_arguments, run=run, side="encoder")]
