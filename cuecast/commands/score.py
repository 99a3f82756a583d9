"""`cuecast score`: subtitles (and the programme's audio) -> the gestural score (JSON)."""

from __future__ import annotations

import argparse
import os
import sys

from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, check_output, print_json


def add_arguments(p: argparse.ArgumentParser) -> None:
    from codec.score import DEFAULT_TIMING, TIMINGS
    from encoder import vad
    p.add_argument("--subs", metavar="FILE", required=True, help="the subtitle file (.srt or .vtt)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--audio", metavar="FILE",
                     help="the programme's audio (any file ffmpeg reads): align the cues to the speech")
    src.add_argument("--media", metavar="FILE",
                     help="the programme itself (MP4, MKV, TS...): its first audio track is used")
    p.add_argument("--encoding", metavar="NAME",
                   help="the subtitle file's encoding, when detection gets it wrong (e.g. cp1252)")
    p.add_argument("--timing", choices=TIMINGS, default=DEFAULT_TIMING,
                   help="phasing of the hand against the speech: the paper's Table II (default) "
                        "or Attina's rules")
    p.add_argument("--vad", choices=tuple(vad.BACKENDS), default=None,
                   help=f"voice activity detector for the alignment (default: {vad.DEFAULT})")
    from encoder.align import METHODS
    p.add_argument("--aligner", choices=METHODS, default=None,
                   help="how cues are aligned to the audio: forced alignment on the phonetic acoustic model "
                        "(acoustic, the default) or DTW against espeak-ng renditions (dtw)")
    p.add_argument("--lexicon", metavar="FILE",
                   help="a TSV of word<TAB>phonemes that overrides espeak-ng and the starter lexicon")
    p.add_argument("-o", "--output", metavar="FILE", required=True, help="where to write score.json")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from codec.errors import InputError
    from encoder import frontend, timing

    audio_path = args.audio or args.media
    for path, what in ((args.subs, "subtitle file"), (audio_path, "audio or media file")):
        if path is not None and not os.path.isfile(path):
            raise InputError(f"{path}: no such {what}")
    check_output(args.output, "score")
    analysis = frontend.analyze_subtitles(args.subs, args.lexicon, encoding=args.encoding)
    audio = sr = None
    if audio_path is not None:
        with Progress(None, f"reading audio of {os.path.basename(audio_path)}"):
            from codec.probe import probe
            # the subtitles count from the file's start, the score from the audio's first sample
            analysis = analysis.shifted(timing.subtitle_offset_ms(probe(audio_path)))
            audio, sr = timing.load_audio(audio_path)
    label = "aligning cues" if audio is not None else "timing cues"
    with Progress(len(analysis.cues), label) as bar:
        done = [0]

        def tick(n: int) -> None:
            bar.update(n - done[0])
            done[0] = n
        score, report = timing.score_analysis(analysis, audio, sr, args.timing, args.vad, tick, args.aligner)
    warnings = list(analysis.warnings)
    if audio is not None:
        warnings += timing.past_the_end(score, len(audio) * 1000 // sr, args.subs)
    try:
        score.save(args.output)
    except OSError as e:
        raise InputError(f"{args.output}: cannot write the score ({e.strerror})") from None
    summary = {"output": args.output, "timing": score.timing, "duration_ms": score.duration_ms,
               "phonemes": len(score.phonemes), "keys": sum(k.kind != "rest" for k in score.keys),
               "rest_keys": sum(k.kind == "rest" for k in score.keys), **report.to_json(),
               "warnings": warnings}
    if args.json:
        print_json(summary)
        return 0
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    how = (f"{summary['aligned_to_audio']} of {summary['cues']} cues aligned to the audio"
           if audio is not None else f"{summary['cues']} cues timed by the duration model (no audio given)")
    print(f"{args.output}: {summary['keys']} keys, {summary['rest_keys']} rests, "
          f"{summary['phonemes']} phonemes; {how}")
    for f in summary["fallbacks"] if audio is not None else []:
        print(f"  cue {f['cue']}: {f['note']}")
    return 0


COMMANDS = [Command(
    name="score", help="subtitles (+ the programme's audio) -> gestural score JSON",
    description="Time the cues: align each cue's phonemes to the programme's speech (espeak-ng\n"
                "reference + DTW, voice activity), or use the duration model where that fails\n"
                "or no audio is given; then phase the hand's gestures (Table II or Attina).\n"
                "The score format is documented in docs/timing.md and codec/score.py.\n\n"
                "examples:\n  cuecast score --subs prog.srt --media prog.mp4 -o prog.score.json\n"
                "  cuecast score --subs prog.srt --timing attina --json -o prog.score.json",
    add_arguments=add_arguments, run=run, side="encoder")]
