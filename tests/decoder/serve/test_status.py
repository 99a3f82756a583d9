"""decoder.serve.status: /health and /metrics, read-only, Prometheus text; JSON log lines."""

from __future__ import annotations

import json
import logging
import urllib.error
import urllib.request

import pytest

from decoder.serve.status import JsonFormatter, Metrics, StatusServer


@pytest.fixture()
def server():
    m = Metrics()
    state = {"healthy": True, "state": "cueing"}
    s = StatusServer(("127.0.0.1", 0), m, lambda: dict(state))
    yield s, m, state
    s.close()


def _get(s, path, method="GET"):
    req = urllib.request.Request(f"http://127.0.0.1:{s.address[1]}{path}", method=method)
    try:
        with urllib.request.urlopen(req, timeout=3) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()


def test_metrics_are_prometheus_text_with_the_layer_counters(server):
    from prometheus_client.parser import text_string_to_metric_families
    s, m, _ = server
    m.packets.labels("K", "good").inc(3)
    m.dropped.inc(2)
    code, ctype, body = _get(s, "/metrics")
    assert code == 200 and ctype.startswith("text/plain")
    fams = {f.name: f for f in text_string_to_metric_families(body.decode())}
    k = [x for x in fams["cuecast_packets"].samples if x.name == "cuecast_packets_total"]
    assert k[0].labels == {"layer": "K", "outcome": "good"} and k[0].value == 3
    assert fams["cuecast_overlay_frames_dropped"].samples[0].value == 2
    assert fams["cuecast_resident_bytes"].samples[0].value > 0


def test_health_says_the_state_and_fails_when_unhealthy(server):
    s, _, state = server
    code, ctype, body = _get(s, "/health")
    assert code == 200 and json.loads(body)["state"] == "cueing"
    state.update(healthy=False, state="no input")
    assert _get(s, "/health")[0] == 503


def test_it_takes_no_commands(server):
    s, _, _ = server
    for method in ("POST", "PUT", "DELETE"):
        assert _get(s, "/health", method)[0] == 405
    assert _get(s, "/reload")[0] == 404
    assert s.address[0] == "127.0.0.1"


def test_log_lines_are_json():
    r = logging.LogRecord("cuecast.serve", logging.INFO, __file__, 1, "state %s", ("cueing",), None)
    r.fields = {"event": "state"}
    d = json.loads(JsonFormatter().format(r))
    assert d["msg"] == "state cueing" and d["level"] == "info" and d["event"] == "state"
