"""encoder.review.server: the JSON API over loopback, the editor's endpoint, and what is refused."""

from __future__ import annotations

import http.client
import json
import os
import socket
import urllib.error
import urllib.request

import pytest

from encoder.review import HOST, ReviewServer

from .conftest import FLAGGED

pytestmark = pytest.mark.slow

PNG = b"\x89PNG\r\n\x1a\n"


def get(srv, path, headers=None):
    req = urllib.request.Request(srv.url.rstrip("/") + path, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def post(srv, path, body, ctype="application/json", headers=None):
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    req = urllib.request.Request(srv.url.rstrip("/") + path, data=data, method="POST",
                                 headers={"Content-Type": ctype, **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def raw(srv, method, path, headers=None):
    """A request with the path sent exactly as given (no client-side normalisation)."""
    c = http.client.HTTPConnection(HOST, srv.port, timeout=60)
    c.putrequest(method, path, skip_host=True)
    c.putheader("Host", (headers or {}).pop("Host", f"{HOST}:{srv.port}"))
    for k, v in (headers or {}).items():
        c.putheader(k, v)
    c.endheaders()
    r = c.getresponse()
    out = r.status, r.read()
    c.close()
    return out


def test_the_server_binds_to_loopback_only(server):
    assert server.server_address[0] == "127.0.0.1"
    assert server.socket.getsockname()[0] == "127.0.0.1"
    with pytest.raises(ValueError):
        ReviewServer(server.session, host="0.0.0.0", port=0)


def test_it_is_not_reachable_on_the_machines_other_addresses(server):
    try:
        addrs = {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
    except socket.gaierror:
        addrs = set()
    addrs = {a for a in addrs if not a.startswith("127.")}
    if not addrs:
        pytest.skip("this machine has no address besides loopback")
    for a in addrs:
        with pytest.raises(OSError):
            socket.create_connection((a, server.port), timeout=2).close()


@pytest.mark.parametrize("path", ["/files/../secret.txt", "/files/%2e%2e/secret.txt", "/files/..%2fsecret.txt",
                                  "/files//etc/passwd", "/files/../../../../etc/passwd"])
def test_paths_outside_the_programmes_folder_are_refused(server, sample, path):
    status, body = raw(server, "GET", path)
    assert status in (403, 404)
    assert b"not for the page" not in body and b"root:" not in body


def test_a_link_out_of_the_folder_is_refused(server, sample):
    link = sample.folder / "escape.txt"
    if not link.exists():
        os.symlink(sample.outside, link)
    status, body = raw(server, "GET", "/files/escape.txt")
    assert status == 403 and b"not for the page" not in body


def test_files_of_the_programmes_folder_are_served(server, sample):
    status, headers, body = get(server, "/files/prog.srt")
    assert status == 200 and body == sample.subs.read_bytes()
    status, headers, body = get(server, "/files/prog.mp4", {"Range": "bytes=4-11"})
    assert status == 206 and body == sample.programme.read_bytes()[4:12] and body[:4] == b"ftyp"
    status, _, _ = get(server, "/static/../session.py")
    assert status == 404


def test_another_host_name_is_refused(server):
    status, body = raw(server, "GET", "/api/cues", {"Host": f"attacker.example:{server.port}"})
    assert status == 403 and FLAGGED.encode() not in body


def test_nothing_but_the_editor_takes_commands(server):
    assert raw(server, "PUT", "/api/lexicon")[0] == 405
    assert raw(server, "DELETE", "/files/prog.srt")[0] == 405
    assert post(server, "/api/cues", {"word": "a"})[0] == 405
    assert post(server, "/api/lexicon", b"word=a", ctype="application/x-www-form-urlencoded")[0] == 415
    assert post(server, "/api/lexicon", {"word": FLAGGED, "phonemes": "ka"},
                headers={"Origin": "http://attacker.example"})[0] == 403
    assert post(server, "/api/lexicon", {"word": FLAGGED, "phonemes": "ka", "run": "rm"})[0] == 400
    assert post(server, "/api/lexicon", b"x" * 5000)[0] == 413
    assert not server.session.lexicon_path.exists()


def test_the_cues_carry_text_phonemes_keys_and_flags(server):
    status, _, body = get(server, "/api/cues")
    j = json.loads(body)
    assert status == 200 and len(j["cues"]) == 3
    w = [w for g in j["cues"][0]["groups"] for w in g["words"] if w["text"] == FLAGGED][0]
    assert w["phonemes"] and w["flags"][0]["reason"] == "not-in-lexicon"
    assert all(1 <= k["shape"] <= 8 and 1 <= k["placement"] <= 5 for k in j["cues"][0]["keys"] if k["kind"] != "rest")
    s = json.loads(get(server, "/api/score")[2])
    assert s["keys"] and s["phonemes"] and s["version"] == 0


def test_the_editor_checks_writes_and_recues(server):
    status, err = post(server, "/api/lexicon", {"word": FLAGGED, "phonemes": "kɔvalqik"})
    assert status == 400 and "'q'" in err["error"]
    before = json.loads(get(server, "/api/cues")[2])["cues"]
    status, edit = post(server, "/api/lexicon", {"word": FLAGGED, "phonemes": "kɔvalʃik"})
    assert status == 200 and edit["changed"] == [1, 3] and edit["version"] == 1
    assert server.session.lexicon_path.read_text("utf-8").splitlines()[-1] == f"{FLAGGED}\tk ɔ v a l ʃ i k"
    after = json.loads(get(server, "/api/cues")[2])["cues"]
    assert after[0]["keys"] != before[0]["keys"] and after[1]["keys"] == before[1]["keys"]
    assert json.loads(get(server, "/api/lexicon")[2])["entries"] == {FLAGGED.lower(): list("kɔvalʃik")}


def test_the_audio_is_served_with_byte_ranges(server):
    status, headers, body = get(server, "/api/audio.wav", {"Range": "bytes=0-43"})
    assert status == 206 and body[:4] == b"RIFF" and len(body) == 44
    total = int(headers["Content-Range"].split("/")[1])
    assert total == 44 + 2 * len(server.audio.samples)
    assert get(server, "/api/audio.wav", {"Range": f"bytes={total}-"})[0] == 416
    pk = json.loads(get(server, "/api/peaks?n=500")[2])
    assert pk["n"] == 500 and len(pk["min"]) == 500 and max(pk["max"]) > 100


def test_key_pictures_are_drawn_by_the_renderer_and_cached(server):
    from PIL import Image
    import io
    status, headers, body = get(server, "/api/key/5-2.png")
    assert status == 200 and body.startswith(PNG) and headers["Content-Type"] == "image/png"
    im = Image.open(io.BytesIO(body)).convert("RGB")
    assert im.size == (120, 120) and len(im.getcolors(1 << 16) or ()) > 100   # a picture, not a flat tile
    assert get(server, "/api/key/5-2.png")[2] == body
    rest = get(server, "/api/key/0-0.png")
    assert rest[0] == 200 and rest[2] != body
    assert get(server, "/api/key/9-1.png")[0] == 404 and get(server, "/api/key/0-3.png")[0] == 404


def test_the_preview_of_a_cue_is_frames_of_the_cuer(server):
    status, _, body = get(server, "/api/preview/2")
    p = json.loads(body)
    assert status == 200 and p["fps"] > 0
    assert p["frames"] == p["duration_ms"] * p["fps"] // 1000
    lo, hi = server.session.preview_window(2)
    assert p["start_ms"] == lo
    first, last = get(server, "/api/preview/2/0.png")[2], get(server, f"/api/preview/2/{p['frames'] // 2}.png")[2]
    assert first.startswith(PNG) and last.startswith(PNG) and first != last   # the cuer moves
    assert get(server, f"/api/preview/2/{p['frames']}.png")[0] == 404
    assert get(server, "/api/preview/42")[0] == 400


def test_the_page_and_its_assets_come_from_the_server(server):
    status, headers, html = get(server, "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert b"http" not in html.replace(b"http-equiv", b"")   # no CDN, nothing fetched elsewhere
    for name in ("review.css", "review.js"):
        status, _, body = get(server, f"/static/{name}")
        assert status == 200 and b"http://" not in body and b"https://" not in body


def test_a_drawing_failure_is_reported_and_tried_again(sample, audio, renderers, tmp_path):
    import threading
    from encoder.review import ReviewSession
    calls = []

    def flaky(shape, placement):
        calls.append((shape, placement))
        if len(calls) == 1:
            raise RuntimeError("no GPU memory")
        return renderers[0](shape, placement)

    srv = ReviewServer(ReviewSession(sample.programme, sample.subs, tmp_path / "l.tsv"), audio, flaky, None, port=0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        status, _, body = get(srv, "/api/key/3-4.png")
        assert status == 500 and b"no GPU memory" in body
        status, _, body = get(srv, "/api/key/3-4.png")
        assert status == 200 and body.startswith(PNG) and len(calls) == 2
        assert get(srv, "/api/preview/1")[0] == 404   # no preview callable: said, not crashed
    finally:
        srv.shutdown()
        srv.server_close()


def test_the_icon_is_served_where_browsers_ask_and_the_page_names_it(server):
    status, headers, body = get(server, "/favicon.ico")
    assert status == 200 and headers["Content-Type"].startswith("image/svg+xml") and body.startswith(b"<svg")
    assert get(server, "/static/favicon.svg")[2] == body
    page = get(server, "/")[2].decode()
    assert '<link rel="icon" href="/static/favicon.svg"' in page
    assert not [r for r in server.refused if "favicon" in r[1]]


def test_the_chart_gives_the_page_the_spellings_the_editor_takes(server):
    from encoder.review.session import check_phonemes
    ch = json.loads(get(server, "/api/chart")[2])
    for alias, sym in ch["aliases"].items():
        assert check_phonemes(alias) == (sym,)            # what the page takes, the server takes
    assert ch["aliases"]["r"] == "ʁ" and "q" not in ch["aliases"] and "q" not in ch["phonemes"]
