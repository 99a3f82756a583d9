"""`cuecast review`: the review page, to check and correct the cues before a programme goes out.

    cuecast review PROGRAMME --subs FILE [--lexicon FILE] [--port 8765] [--no-browser]

Serves a local page (http://127.0.0.1:PORT/, loopback only) with every cue's
text, phonemes and keys (small pictures drawn by the product's renderer), the
words the front end was unsure of marked, a timeline of the gestural score
over the programme's waveform with the audio playable and the cuer preview of
the selected cue, and an editor for a word's pronunciation that writes the
user lexicon (default: PROGRAMME's folder, NAME.lexicon.tsv) and re-cues
every cue live. Stop it with Ctrl-C.
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import time

from cuecast.cli import Command
from cuecast.cliutil import add_json, is_quiet, print_json

#: the key pictures' size (pixels a side) and the preview's
KEY_SIZE = (120, 120)
PREVIEW_SIZE = (240, 240)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from codec.score import DEFAULT_TIMING, TIMINGS
    p.add_argument("programme", metavar="PROGRAMME", help="the programme (mp4, ts, mkv, wav...): its audio times the cues")
    p.add_argument("--subs", required=True, metavar="FILE", help="its subtitles (SRT or WebVTT)")
    p.add_argument("--lexicon", metavar="FILE",
                   help="the user lexicon TSV the editor writes (default: NAME.lexicon.tsv beside PROGRAMME)")
    p.add_argument("--port", type=int, default=8765, help="port on 127.0.0.1 (default 8765; 0: any free port)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser; print the address only")
    p.add_argument("--no-audio", action="store_true",
                   help="do not decode the programme's audio: cues timed by the duration model, no waveform")
    p.add_argument("--timing", choices=TIMINGS, default=DEFAULT_TIMING,
                   help=f"phasing of hand and speech (default {DEFAULT_TIMING})")
    p.add_argument("--no-pictures", action="store_true", help="no key pictures or preview (no renderer needed)")
    add_json(p)


def _png(rgb) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG", optimize=False, compress_level=6)
    return buf.getvalue()


#: the thread every OpenGL call runs on (a context belongs to the thread that made it)
_GL_THREAD = None


def _on_gl_thread(fn):
    def call(*args):
        global _GL_THREAD
        if _GL_THREAD is None:
            from concurrent.futures import ThreadPoolExecutor
            _GL_THREAD = ThreadPoolExecutor(max_workers=1, thread_name_prefix="review-gl")
        return _GL_THREAD.submit(fn, *args).result()
    return call


def renderer_callables():
    """render_key(shape, placement) -> PNG and render_preview(score, fps) -> [PNG] on decoder.render.

    The renderers are made on first use; every call runs on one thread of
    this process, whichever thread calls.
    """
    state: dict = {}

    def _r(size):
        from decoder.render.renderer import make_renderer
        if size not in state:
            state[size] = make_renderer(size)
        return state[size]

    def render_key(shape: int, placement: int) -> bytes:
        from decoder.render import sheets
        from decoder.render.renderer import composite
        cam = sheets.rest_camera() if shape == 0 else None
        return _png(composite(sheets.key_picture(_r(KEY_SIZE), shape, placement, camera=cam)))

    def render_preview(score, fps: int) -> list[bytes]:
        from decoder.render.drive import ScoreDriver
        from decoder.render.renderer import composite
        drv = ScoreDriver(score, fps=fps)          # the synthesizer's cuer, as `cuecast decode` draws it
        r = _r(PREVIEW_SIZE)
        n = max(1, score.duration_ms * fps // 1000)
        return [_png(composite(img)) for img in drv.frames(r, [(i * 1000 + fps // 2) // fps for i in range(n)])]

    return _on_gl_thread(render_key), _on_gl_thread(render_preview)


def run(args: argparse.Namespace) -> int:
    from codec.errors import InputError
    from encoder.review import Programme, ReviewServer, ReviewSession

    for path, what in ((args.programme, "programme"), (args.subs, "subtitle file")):
        if not os.path.isfile(path):
            raise InputError(f"{path}: no such {what}")
    if args.lexicon and not os.path.isdir(os.path.dirname(os.path.abspath(args.lexicon))):
        raise InputError(f"{args.lexicon}: its folder does not exist")
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port {args.port}: give 0 to 65535")
    quiet = is_quiet() or args.json

    def say(what: str) -> None:
        if not quiet:
            print(f"cuecast review: {what}…", file=sys.stderr, flush=True)

    t0 = time.monotonic()
    audio = None
    if not args.no_audio:
        say("decoding the programme's audio")
        audio = Programme.decode(args.programme)
    t1 = time.monotonic()
    session = ReviewSession(args.programme, args.subs, args.lexicon, audio=audio, timing=args.timing,
                            progress=say)
    t2 = time.monotonic()
    rk = rp = None
    if not args.no_pictures:
        rk, rp = renderer_callables()
    try:
        server = ReviewServer(session, audio, rk, rp, port=args.port)
    except OSError as e:
        raise InputError(f"cannot listen on 127.0.0.1:{args.port} ({e.strerror}); give another --port") from None
    server.drawing.warm_up()
    flags = sum(c["n_flags"] for c in session.cues_json()["cues"])
    if args.json:
        print_json({"url": server.url, "cues": len(session.analysis.cues), "flags": flags,
                    "lexicon": str(session.lexicon_path), "decode_s": round(t1 - t0, 2),
                    "cue_s": round(t2 - t1, 2), "timing": session.report.to_json()})
        sys.stdout.flush()
    else:
        print(f"{server.url}  ({len(session.analysis.cues)} cues, {flags} words to check; "
              f"lexicon {session.lexicon_path}); Ctrl-C to stop", flush=True)
    if not args.no_browser:
        import webbrowser
        webbrowser.open(server.url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


COMMANDS = [Command(
    name="review", help="serve the review page: check and correct the cues before encoding",
    description=__doc__, add_arguments=add_arguments, run=run, side="encoder")]
