"""encoder.batch.record: the sidecar says done only while inputs, options, key and output are the same."""

from __future__ import annotations

import os

from encoder.batch import record

OPTS = {"carriers": "audio", "timing": "gibert2005", "window_ms": 2000}
KEY = b"broadcaster key"


def _done(tmp_path, verified=True):
    prog, subs, out = tmp_path / "p.mp4", tmp_path / "p.srt", tmp_path / "p.cs.mp4"
    prog.write_bytes(os.urandom(5000))
    subs.write_text("1\n00:00:01,000 --> 00:00:02,000\nBonjour\n", encoding="utf-8")
    out.write_bytes(os.urandom(7000))
    rec = record.make("p", str(prog), str(subs), OPTS, KEY, out, record.sha256(out), {"ok": verified}, {})
    record.save(out, rec)
    return prog, subs, out


def test_a_verified_output_with_unchanged_inputs_is_done(tmp_path):
    prog, subs, out = _done(tmp_path)
    assert record.is_done(out, str(prog), str(subs), OPTS, KEY)[:2] == (True, "done")
    assert oct(record.sidecar_path(out).stat().st_mode & 0o777) != oct(0o600)    # not a private temp file
    assert KEY.hex() not in record.sidecar_path(out).read_text() and "broadcaster" not in \
        record.sidecar_path(out).read_text()


def test_an_input_touched_but_not_changed_is_still_done_and_a_changed_one_is_not(tmp_path):
    prog, subs, out = _done(tmp_path)
    st = prog.stat()
    os.utime(prog, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert record.is_done(out, str(prog), str(subs), OPTS, KEY)[0]
    data = bytearray(prog.read_bytes())
    data[100] ^= 1                                                 # same size, one bit
    prog.write_bytes(bytes(data))
    assert record.is_done(out, str(prog), str(subs), OPTS, KEY)[:2] == (False, "programme changed")


def test_changed_subtitles_options_or_key_mean_encode_again(tmp_path):
    prog, subs, out = _done(tmp_path)
    assert record.is_done(out, str(prog), str(subs), {**OPTS, "timing": "attina"}, KEY)[1] == "options changed"
    assert record.is_done(out, str(prog), str(subs), OPTS, b"another key")[1] == "another key"
    assert record.is_done(out, str(prog), None, OPTS, KEY)[1] == "subtitles changed"
    subs.write_text("1\n00:00:01,000 --> 00:00:02,000\nBonsoir\n", encoding="utf-8")
    assert record.is_done(out, str(prog), str(subs), OPTS, KEY)[1] == "subtitles changed"


def test_an_output_edited_or_gone_or_never_verified_is_not_done(tmp_path):
    prog, subs, out = _done(tmp_path)
    data = bytearray(out.read_bytes())
    data[-1] ^= 0xFF
    out.write_bytes(bytes(data))
    assert record.is_done(out, str(prog), str(subs), OPTS, KEY)[1] == "output changed"
    out.unlink()
    assert record.is_done(out, str(prog), str(subs), OPTS, KEY)[1] == "no output"
    (tmp_path / "x").mkdir()
    prog2, subs2, out2 = _done(tmp_path / "x", verified=False)
    assert record.is_done(out2, str(prog2), str(subs2), OPTS, KEY)[1] == "not verified"
    record.sidecar_path(out2).write_text("{ half a reco", encoding="utf-8")
    assert record.is_done(out2, str(prog2), str(subs2), OPTS, KEY)[1] == "no record"
