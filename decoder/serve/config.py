"""The daemon's settings: defaults, a JSON config file, the command line on top.

    cfg = load(path=None, **overrides) -> ServeConfig      (InputError on anything wrong)

A config file is a JSON object whose keys are ServeConfig's fields, e.g.::

    {"input": "udp://127.0.0.1:5000", "output": "hls:/var/lib/cuecast/hls",
     "delay_ms": 500, "corner": "bottom-left", "key_file": "/etc/cuecast/key"}

SIGHUP reloads the file: the fields marked *live* below take effect at once
(look, delays, logging); the others (input, output, HTTP address, key) at the
next input session, which the reload starts.
"""

from __future__ import annotations

import ipaddress
import json
from dataclasses import dataclass, fields, replace
from pathlib import Path
from urllib.parse import urlsplit

from codec.errors import InputError

#: what the defaults promise: added latency at most this (ms)
MAX_LATENCY_MS = 1000


@dataclass(frozen=True)
class ServeConfig:
    input: str = ""                    #: udp://127.0.0.1:PORT, http://127.0.0.1:PORT/PATH, file:PATH (or a path)
    output: str = ""                   #: udp://127.0.0.1:PORT (MPEG-TS), hls:FOLDER, or "none"
    overlay: str = ""                  #: the cuer alone, RGBA: udp://HOST:PORT or a path (NUT, rawvideo rgba)
    events: str = ""                   #: JSON lines of keys and status: udp://HOST:PORT or a path ('-' stdout)
    http: str = "127.0.0.1:8080"       #: /health and /metrics ("" or "none": off)
    key_file: str = ""                 #: the broadcaster's key (default: the public test key)
    delay_ms: int = 300                #: live: each programme frame goes out this long after it was decoded
    max_latency_ms: int = MAX_LATENCY_MS   #: live: frames later than this are not waited for (no overlay)
    loss_ms: int = 1500                #: live: no input bytes for this long = input lost (session ends)
    idle_ms: int = 2500                #: live: no decoded cue window covering now for this long: overlay off
    corner: str = "bottom-right"       #: live
    size: str = "30%"                  #: live (at the next session for the overlay stream's size)
    overlay_size: int = 240            #: the overlay stream's side in pixels
    backend: str = ""                  #: renderer: gl, cpu or "" (auto)
    aa: str = "fxaa"
    video_bitrate: str = "1500k"
    log_level: str = "info"            #: live
    allow_remote_http: bool = False    #: bind /health and /metrics beyond loopback (still read-only)
    loop: bool = False                 #: a file input: play it again and again

    def http_address(self) -> tuple[str, int] | None:
        if self.http in ("", "none", "off"):
            return None
        host, _, port = self.http.rpartition(":")
        host = host.strip("[]") or "127.0.0.1"
        try:
            p = int(port)
            if not 0 <= p < 65536:
                raise ValueError
        except ValueError:
            raise InputError(f"--http {self.http!r}: give HOST:PORT, e.g. 127.0.0.1:8080") from None
        if not self.allow_remote_http and not _is_loopback(host):
            raise InputError(f"--http {self.http!r}: the status server binds to loopback only "
                             f"(127.0.0.1); set allow_remote_http in the config file to serve it beyond")
        return host, p


LIVE = ("delay_ms", "max_latency_ms", "loss_ms", "idle_ms", "corner", "size", "log_level")


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_input(url: str) -> tuple[str, object]:
    """("udp", (host, port)) | ("http", url) | ("file", Path)."""
    if not url:
        raise InputError("--input: give udp://127.0.0.1:PORT, http://HOST:PORT/PATH or a file")
    u = urlsplit(url)
    if u.scheme == "udp":
        if not u.hostname or not u.port:
            raise InputError(f"--input {url}: give udp://HOST:PORT (e.g. udp://127.0.0.1:5000)")
        return "udp", (u.hostname, u.port)
    if u.scheme in ("http", "https"):
        return "http", url
    path = Path(url[5:] if url.startswith("file:") else url)
    if not path.is_file():
        raise InputError(f"--input {url}: no such file (or give udp://HOST:PORT / http://HOST:PORT/PATH)")
    return "file", path


def _udp_address(u, url: str, what: str) -> tuple[str, int]:
    if not u.hostname or not u.port:
        raise InputError(f"--{what} {url}: give udp://HOST:PORT")
    return u.hostname, u.port


def parse_output(url: str) -> tuple[str, object]:
    """("udp", (host, port)) | ("hls", folder) | ("none", None)."""
    if url in ("", "none"):
        return "none", None
    u = urlsplit(url)
    if u.scheme == "udp":
        return "udp", _udp_address(u, url, "output")
    if u.scheme == "hls" or url.endswith(".m3u8"):
        p = Path(url[4:] if url.startswith("hls:") else url)
        folder = p if not url.endswith(".m3u8") else p.parent
        if not folder.parent.is_dir():
            raise InputError(f"--output {url}: the folder {folder.parent} does not exist")
        return "hls", folder
    raise InputError(f"--output {url}: give udp://HOST:PORT (MPEG-TS), hls:FOLDER, or none")


def parse_sink(url: str, what: str) -> tuple[str, object]:
    """For --overlay / --events: ("udp", (host, port)) | ("file", path) | ("stdout", None) | ("none", None)."""
    if url in ("", "none"):
        return "none", None
    if url == "-":
        return "stdout", None
    u = urlsplit(url)
    if u.scheme == "udp":
        return "udp", _udp_address(u, url, what)
    p = Path(url)
    if not p.resolve().parent.is_dir():
        raise InputError(f"--{what} {url}: the folder {p.resolve().parent} does not exist")
    return "file", p


def load(path: str | Path | None = None, **overrides) -> ServeConfig:
    """Defaults, then the config file, then the non-None overrides (the command line)."""
    values: dict = {}
    if path:
        p = Path(path)
        try:
            values = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError(f"--config {p}: no such file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"--config {p}: not a JSON object of settings ({e})") from None
        if not isinstance(values, dict):
            raise InputError(f"--config {p}: the file must hold a JSON object of settings")
    known = {f.name: f for f in fields(ServeConfig)}
    bad = sorted(set(values) - set(known))
    if bad:
        raise InputError(f"--config {path}: unknown setting(s) {', '.join(bad)}; known: {', '.join(known)}")
    cfg = ServeConfig()
    for k, v in {**values, **{k: v for k, v in overrides.items() if v is not None}}.items():
        want = type(getattr(cfg, k))
        if want is bool and not isinstance(v, bool) or want is int and (not isinstance(v, int) or isinstance(v, bool)) \
                or want is str and not isinstance(v, str):
            raise InputError(f"setting {k}: expected a {want.__name__}, got {v!r}")
        cfg = replace(cfg, **{k: v})
    check(cfg)
    return cfg


def check(cfg: ServeConfig) -> None:
    from decoder.mux import CORNERS, parse_size
    parse_input(cfg.input)
    parse_output(cfg.output)
    parse_sink(cfg.overlay, "overlay")
    parse_sink(cfg.events, "events")
    cfg.http_address()
    parse_size(cfg.size)
    if cfg.corner not in CORNERS:
        raise InputError(f"corner {cfg.corner!r}: one of {', '.join(CORNERS)}")
    if not 0 <= cfg.delay_ms <= cfg.max_latency_ms:
        raise InputError(f"delay_ms {cfg.delay_ms}: between 0 and max_latency_ms ({cfg.max_latency_ms})")
    if cfg.max_latency_ms > 10000 or cfg.loss_ms < 200 or cfg.idle_ms < 200:
        raise InputError("max_latency_ms at most 10000, loss_ms and idle_ms at least 200")
    if not 32 <= cfg.overlay_size <= 1080:
        raise InputError(f"overlay_size {cfg.overlay_size}: between 32 and 1080 pixels")
    from decoder.render.gl import BACKENDS
    if cfg.backend not in ("", *BACKENDS):
        raise InputError(f"backend {cfg.backend!r}: gl, cpu or auto")
    if cfg.log_level not in ("debug", "info", "warning", "error"):
        raise InputError(f"log_level {cfg.log_level!r}: debug, info, warning or error")
