"""decoder.serve.config: defaults, the config file, the command line on top; loopback unless told."""

from __future__ import annotations

import json

import pytest

from codec.errors import InputError
from decoder.serve import config as C


def test_defaults_bind_loopback_and_keep_the_latency_budget():
    cfg = C.load(None, input="udp://127.0.0.1:5000", output="none")
    assert cfg.http_address() == ("127.0.0.1", 8080)
    assert 0 <= cfg.delay_ms < cfg.max_latency_ms <= 1000


def test_the_command_line_overrides_the_file_and_unknown_settings_are_named(tmp_path):
    p = tmp_path / "serve.json"
    p.write_text(json.dumps({"input": "udp://127.0.0.1:5000", "output": "none", "corner": "top-left",
                             "delay_ms": 200}))
    cfg = C.load(p, delay_ms=100, corner=None)
    assert cfg.corner == "top-left" and cfg.delay_ms == 100
    p.write_text(json.dumps({"input": "udp://127.0.0.1:5000", "colour": "red"}))
    with pytest.raises(InputError, match="colour"):
        C.load(p)
    p.write_text("{not json")
    with pytest.raises(InputError, match="serve.json"):
        C.load(p)
    with pytest.raises(InputError, match="no such file"):
        C.load(tmp_path / "missing.json")


@pytest.mark.parametrize("bad, match", [
    ({"http": "0.0.0.0:8080"}, "loopback"),
    ({"http": "127.0.0.1:http"}, "HOST:PORT"),
    ({"input": "udp://127.0.0.1"}, "HOST:PORT"),
    ({"input": "/no/such/file.ts"}, "no such file"),
    ({"output": "rtmp://x"}, "udp://HOST:PORT"),
    ({"delay_ms": 5000}, "delay_ms"),
    ({"corner": "middle"}, "corner"),
    ({"delay_ms": "300"}, "expected a int"),
])
def test_bad_settings_are_one_line_errors_saying_what_to_give(bad, match):
    with pytest.raises(InputError, match=match):
        C.load(None, **{"input": "udp://127.0.0.1:5000", "output": "none", **bad})


def test_remote_status_only_when_the_config_says_so():
    cfg = C.load(None, input="udp://127.0.0.1:5000", output="none", http="0.0.0.0:9000", allow_remote_http=True)
    assert cfg.http_address() == ("0.0.0.0", 9000)


def test_outputs_and_sinks(tmp_path):
    assert C.parse_output("udp://127.0.0.1:6000") == ("udp", ("127.0.0.1", 6000))
    assert C.parse_output(f"hls:{tmp_path}/hls") == ("hls", tmp_path / "hls")
    assert C.parse_sink("-", "events") == ("stdout", None)
    assert C.parse_sink(str(tmp_path / "ev.jsonl"), "events")[0] == "file"
    with pytest.raises(InputError, match="does not exist"):
        C.parse_sink(str(tmp_path / "no" / "ev.jsonl"), "events")
