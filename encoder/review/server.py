"""The review page's local web server: 127.0.0.1 only, a JSON API, the page's own assets.

input:  a ``ReviewSession``, the programme's decoded audio (or None), and two
        drawing callables made by the command from the product's renderer
        (this package does not import the decoder):
          render_key(shape, placement) -> PNG bytes       the key pictures
          render_preview(score, fps) -> [PNG bytes, ...]  the cuer preview frames
output: ``ReviewServer(...).serve_forever()``.

Routes (GET unless said):
  /                          the page (static/index.html); /static/NAME its CSS, JS and icon
  /favicon.ico               the icon (static/favicon.svg), for browsers that ask there
  /api/cues                  cues: text, words with phonemes and flags, keys, timing
  /api/score                 the gestural score (codec.score JSON)
  /api/peaks?n=N             the waveform: N min/max buckets
  /api/audio.wav             the programme's audio (byte ranges for seeking)
  /api/key/S-P.png           shape S at placement P (0-0: rest), cached
  /api/preview/C             {fps, frames, version} of cue C's preview; /api/preview/C/I.png frame I
  /api/chart                 the chart's phonemes, and the shape / placement of each
  /api/lexicon               the user lexicon; POST {"word", "phonemes"}: the editor
  /files/PATH                a file of the programme's folder (nothing outside it)

Safety: the socket binds to 127.0.0.1 and nothing else; requests whose Host
is not this loopback address and port are refused (DNS rebinding); the only
command taken is the editor's POST (JSON body of at most 4 KiB, same origin);
/files never leaves the programme's folder (symbolic links included).
"""

from __future__ import annotations

import json
import logging
import mimetypes
import re
import sys
import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Callable
from urllib.parse import parse_qs, unquote, urlsplit

from codec import chart
from codec.errors import CuecastError

#: the only address the server binds to
HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: frames per second of the cuer preview
PREVIEW_FPS = 12
#: previews kept in memory (cue, version)
PREVIEW_CACHE = 12
#: the largest request body taken (the editor's JSON)
MAX_BODY = 4096
STATIC_FILES = ("index.html", "review.css", "review.js", "favicon.svg")

log = logging.getLogger(__name__)

RenderKey = Callable[[int, int], bytes]
RenderPreview = Callable[[object, int], list]


def all_keys() -> list[tuple[int, int]]:
    """Every key picture the page can show: 8 shapes x 5 placements, and the rest."""
    return [(s, p) for s in range(1, chart.N_SHAPES + 1) for p in range(1, chart.N_PLACEMENTS + 1)] + [(0, 0)]


class Drawing:
    """The renderer's callables, run on one thread (an OpenGL context lives on the thread that made it)."""

    def __init__(self, render_key: RenderKey | None, render_preview: RenderPreview | None):
        self.render_key, self.render_preview = render_key, render_preview
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="review-render")
        self._keys: dict[tuple[int, int], object] = {}
        self._previews: OrderedDict[tuple[int, int], object] = OrderedDict()
        self._lock = threading.Lock()

    def warm_up(self) -> None:
        """Queue every key picture (they are then served from memory)."""
        if self.render_key is not None:
            for k in all_keys():
                self.key(*k, wait=False)

    def key(self, shape: int, placement: int, wait: bool = True):
        with self._lock:
            fut = self._keys.get((shape, placement))
            if fut is None:
                fut = self._keys[(shape, placement)] = self._pool.submit(self.render_key, shape, placement)
        if not wait:
            return None
        try:
            return fut.result()
        except Exception:
            with self._lock:  # not cached: the next request tries again
                self._keys.pop((shape, placement), None)
            raise

    def preview(self, cue: int, version: int, make_score: Callable[[], object]) -> list:
        with self._lock:
            fut = self._previews.get((cue, version))
            if fut is None:
                score = make_score()
                fut = self._pool.submit(self.render_preview, score, PREVIEW_FPS)
                self._previews[(cue, version)] = fut
                while len(self._previews) > PREVIEW_CACHE:
                    self._previews.popitem(last=False)
            else:
                self._previews.move_to_end((cue, version))
        try:
            return fut.result()
        except Exception:
            with self._lock:
                self._previews.pop((cue, version), None)
            raise

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


class ReviewServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, session, audio=None, render_key: RenderKey | None = None,
                 render_preview: RenderPreview | None = None, port: int = DEFAULT_PORT, host: str = HOST):
        if host != HOST:
            raise ValueError(f"the review server binds to {HOST} only, not {host!r}")
        self.session = session
        self.audio = audio
        self.drawing = Drawing(render_key, render_preview)
        self._wav: bytes | None = None
        self._wav_lock = threading.Lock()
        self.refused: list[tuple[str, str, int]] = []     # (method, path, status) of every error answered
        super().__init__((HOST, int(port)), Handler)

    @property
    def port(self) -> int:
        return int(self.server_address[1])

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/"

    def wav(self) -> bytes | None:
        if self.audio is None:
            return None
        with self._wav_lock:
            if self._wav is None:
                self._wav = self.audio.wav_bytes()
            return self._wav

    def handle_error(self, request, client_address) -> None:
        log.warning("review server: request from %s failed: %s", client_address[0], sys.exc_info()[1])

    def server_close(self) -> None:
        self.drawing.close()
        super().server_close()


class _Unsatisfiable(Exception):
    def __init__(self, n: int):
        super().__init__(n)
        self.n = n


class HTTPError(Exception):
    def __init__(self, status: HTTPStatus, message: str):
        super().__init__(message)
        self.status, self.message = status, message


def inside(folder: Path, rel: str) -> Path:
    """``folder/rel`` if it is a file inside ``folder`` once every link is resolved, else HTTPError."""
    base = folder.resolve()
    if "\x00" in rel:
        raise HTTPError(HTTPStatus.BAD_REQUEST, "bad path")
    target = (base / rel.lstrip("/")).resolve()
    if target != base and base not in target.parents:
        raise HTTPError(HTTPStatus.FORBIDDEN, f"{rel}: outside the programme's folder")
    if not target.is_file():
        raise HTTPError(HTTPStatus.NOT_FOUND, f"{rel}: no such file in the programme's folder")
    return target


_KEY = re.compile(r"^/api/key/(\d)-(\d)\.png$")
_PREVIEW = re.compile(r"^/api/preview/(\d+)(?:/(\d+)\.png)?$")


class Handler(BaseHTTPRequestHandler):
    server: ReviewServer
    server_version = "cuecast-review"
    sys_version = ""

    def log_message(self, fmt, *args):  # the command prints its own progress; no per-request lines
        pass

    # -- plumbing ---------------------------------------------------------------------------

    def _send(self, status: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store" if ctype.startswith("application/json") else "no-cache")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", "default-src 'self'; img-src 'self' data:; "
                         "media-src 'self'; connect-src 'self'; style-src 'self'; script-src 'self'")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj, status: int = 200) -> None:
        self._send(status, json.dumps(obj, ensure_ascii=False).encode("utf-8"), "application/json; charset=utf-8")

    def _error(self, status: HTTPStatus, message: str) -> None:
        self.server.refused.append((self.command, self.path, int(status)))
        self._json({"error": message, "status": int(status)}, int(status))

    def _check_host(self) -> None:
        host = (self.headers.get("Host") or "").strip().lower()
        ok = {f"{HOST}:{self.server.port}", f"localhost:{self.server.port}"}
        if host not in ok:
            raise HTTPError(HTTPStatus.FORBIDDEN, f"this server answers {HOST}:{self.server.port} only")

    def _dispatch(self, fn) -> None:
        try:
            self._check_host()
            fn()
        except HTTPError as e:
            self._error(e.status, e.message)
        except CuecastError as e:
            self._error(HTTPStatus.BAD_REQUEST, str(e))
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as e:  # a fault of ours: one line in the log, a 500 to the page
            log.warning("review server: %s %s: %s: %s", self.command, self.path, type(e).__name__, e)
            try:
                self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(e).__name__}: {e}")
            except OSError:
                pass

    def do_GET(self):
        self._dispatch(self._get)

    def do_HEAD(self):
        self._dispatch(self._get)

    def do_POST(self):
        self._dispatch(self._post)

    def _refuse(self):
        self._dispatch(lambda: (_ for _ in ()).throw(
            HTTPError(HTTPStatus.METHOD_NOT_ALLOWED, "the review server takes GET, and POST /api/lexicon only")))

    do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse

    # -- GET --------------------------------------------------------------------------------

    def _get(self) -> None:
        url = urlsplit(self.path)
        path = unquote(url.path)
        q = parse_qs(url.query)
        s = self.server.session
        if path in ("/", "/index.html"):
            return self._static("index.html")
        if path == "/favicon.ico":
            return self._static("favicon.svg")
        if path.startswith("/static/"):
            return self._static(path[len("/static/"):])
        if path == "/api/cues":
            return self._json(s.cues_json())
        if path == "/api/score":
            return self._json(s.score_json())
        if path == "/api/lexicon":
            return self._json(s.lexicon_json())
        if path == "/api/chart":
            return self._json(chart_json())
        if path == "/api/peaks":
            if self.server.audio is None:
                raise HTTPError(HTTPStatus.NOT_FOUND, "no audio: the review runs without the programme's sound")
            try:
                n = int(q.get("n", ["2000"])[0])
            except ValueError:
                raise HTTPError(HTTPStatus.BAD_REQUEST, "n must be a whole number of buckets") from None
            return self._json(self.server.audio.peaks(n))
        if path == "/api/audio.wav":
            wav = self.server.wav()
            if wav is None:
                raise HTTPError(HTTPStatus.NOT_FOUND, "no audio: the review runs without the programme's sound")
            return self._ranged(wav, "audio/wav")
        m = _KEY.match(path)
        if m:
            shape, placement = int(m.group(1)), int(m.group(2))
            if (shape, placement) not in all_keys():
                raise HTTPError(HTTPStatus.NOT_FOUND, f"no key {shape}-{placement}: shapes 1-8, placements 1-5, 0-0 rest")
            if self.server.drawing.render_key is None:
                raise HTTPError(HTTPStatus.NOT_FOUND, "key pictures are off (no renderer)")
            return self._send(200, self.server.drawing.key(shape, placement), "image/png",
                              {"Cache-Control": "max-age=86400"})
        m = _PREVIEW.match(path)
        if m:
            return self._preview(int(m.group(1)), None if m.group(2) is None else int(m.group(2)), q)
        if path.startswith("/files/"):
            f = inside(s.folder, path[len("/files/"):])
            ctype = mimetypes.guess_type(f.name)[0] or "application/octet-stream"
            return self._file(f, ctype)
        raise HTTPError(HTTPStatus.NOT_FOUND, f"{path}: nothing here")

    def _static(self, name: str) -> None:
        if name not in STATIC_FILES:
            raise HTTPError(HTTPStatus.NOT_FOUND, f"{name}: no such asset")
        body = resources.files(__package__).joinpath("static", name).read_bytes()
        ctype = {"html": "text/html", "css": "text/css", "js": "text/javascript",
                 "svg": "image/svg+xml"}[name.rsplit(".", 1)[1]]
        self._send(200, body, ctype + "; charset=utf-8", {"Cache-Control": "max-age=86400"} if name.endswith(".svg")
                   else None)

    def _range(self, n: int) -> tuple[int, int] | None:
        """The byte range asked for (first, last), None for the whole; HTTPError 416 if unsatisfiable."""
        rng = self.headers.get("Range")
        m = re.fullmatch(r"bytes=(\d*)-(\d*)", rng.strip()) if rng else None
        if not m or not (m.group(1) or m.group(2)):
            return None
        if m.group(1):
            a = int(m.group(1))
            b = min(int(m.group(2)), n - 1) if m.group(2) else n - 1
        else:
            a, b = max(0, n - int(m.group(2))), n - 1
        if a >= n or a > b:
            raise _Unsatisfiable(n)
        return a, b

    def _ranged(self, body: bytes, ctype: str) -> None:
        extra = {"Accept-Ranges": "bytes"}
        try:
            r = self._range(len(body))
        except _Unsatisfiable as e:
            return self._send(416, b"", ctype, {"Content-Range": f"bytes */{e.n}"})
        if r is None:
            return self._send(200, body, ctype, extra)
        extra["Content-Range"] = f"bytes {r[0]}-{r[1]}/{len(body)}"
        self._send(206, body[r[0]:r[1] + 1], ctype, extra)

    def _file(self, path: Path, ctype: str) -> None:
        """A file of the folder, streamed (a programme may be gigabytes), byte ranges honoured."""
        n = path.stat().st_size
        try:
            r = self._range(n)
        except _Unsatisfiable:
            return self._send(416, b"", ctype, {"Content-Range": f"bytes */{n}"})
        a, b = r if r is not None else (0, n - 1)
        self.send_response(206 if r is not None else 200)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(max(0, b - a + 1)))
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("X-Content-Type-Options", "nosniff")
        if r is not None:
            self.send_header("Content-Range", f"bytes {a}-{b}/{n}")
        self.end_headers()
        if self.command == "HEAD":
            return
        with open(path, "rb") as f:
            f.seek(a)
            left = b - a + 1
            while left > 0:
                chunk = f.read(min(1 << 20, left))
                if not chunk:
                    break
                self.wfile.write(chunk)
                left -= len(chunk)

    def _preview(self, cue: int, frame: int | None, q) -> None:
        s = self.server.session
        d = self.server.drawing
        if d.render_preview is None:
            raise HTTPError(HTTPStatus.NOT_FOUND, "the cuer preview is off (no renderer)")
        s.cue(cue)  # an unknown cue is an error before any drawing
        version = s.version
        frames = d.preview(cue, version, lambda: s.preview_score(cue))
        if frame is None:
            lo, hi = s.preview_window(cue)
            return self._json({"cue": cue, "version": version, "fps": PREVIEW_FPS, "frames": len(frames),
                               "start_ms": lo, "duration_ms": hi - lo})
        if not 0 <= frame < len(frames):
            raise HTTPError(HTTPStatus.NOT_FOUND, f"cue {cue}'s preview has {len(frames)} frames")
        self._send(200, frames[frame], "image/png")

    # -- POST: the editor -------------------------------------------------------------------

    def _post(self) -> None:
        if urlsplit(self.path).path != "/api/lexicon":
            raise HTTPError(HTTPStatus.METHOD_NOT_ALLOWED, "the only command is POST /api/lexicon")
        origin = self.headers.get("Origin")
        if origin is not None and origin.rstrip("/") not in (f"http://{HOST}:{self.server.port}",
                                                             f"http://localhost:{self.server.port}"):
            raise HTTPError(HTTPStatus.FORBIDDEN, "the editor takes requests from its own page only")
        if not (self.headers.get("Content-Type") or "").startswith("application/json"):
            raise HTTPError(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "send the correction as application/json")
        try:
            n = int(self.headers.get("Content-Length") or "0")
        except ValueError:
            n = -1
        if not 0 < n <= MAX_BODY:
            raise HTTPError(HTTPStatus.REQUEST_ENTITY_TOO_LARGE if n > MAX_BODY else HTTPStatus.LENGTH_REQUIRED,
                            f"a correction is a JSON body of at most {MAX_BODY} bytes")
        try:
            body = json.loads(self.rfile.read(n).decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise HTTPError(HTTPStatus.BAD_REQUEST, 'send {"word": ..., "phonemes": ...} as JSON') from None
        if not isinstance(body, dict) or set(body) - {"word", "phonemes"}:
            raise HTTPError(HTTPStatus.BAD_REQUEST, 'send {"word": ..., "phonemes": ...} and nothing else')
        edit = self.server.session.set_pronunciation(body.get("word"), body.get("phonemes", ""))
        self._json(edit.to_json())


def chart_json() -> dict:
    out = {"phonemes": chart.inventory(), "shapes": {}, "placements": {},
           "placement_names": {str(k): v for k, v in chart.PLACEMENT_NAMES.items()},
           # other tools' spellings the server takes for the chart's (the page checks an entry as it would)
           "aliases": {k: v for k, v in chart.ALIASES.items() if v in chart.table()}}
    for p in chart.inventory():
        if chart.is_vowel(p):
            out["placements"][p] = chart.placement_of(p)
        else:
            out["shapes"][p] = chart.shape_of(p)
    return out
