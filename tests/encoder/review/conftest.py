"""A small programme of our own for the review tests: synthesized French speech with names
espeak has to guess, a number to expand, noise and a music-like hum, over a plain picture,
and subtitles timed off by a few hundred milliseconds as a broadcaster's are."""

from __future__ import annotations

import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

RATE = 24000
#: (start ms in the audio, text spoken, subtitle start/end ms as the file has them)
LINES = (
    (600, "Bonjour, ici Kowalczyk à Bordeaux.", 400, 3300),
    (4100, "Le train part à 20 h 30.", 4300, 6600),
    (7200, "Merci, monsieur Kowalczyk.", 6900, 9100),
)
FLAGGED = "Kowalczyk"
DURATION_MS = 10000


@dataclass
class Sample:
    folder: Path
    programme: Path
    subs: Path
    outside: Path       # a file next to the programme's folder, which the server must not serve


def _srt_time(ms: int) -> str:
    return f"{ms // 3600000:02d}:{ms // 60000 % 60:02d}:{ms // 1000 % 60:02d},{ms % 1000:03d}"


@pytest.fixture(scope="session")
def sample(tmp_path_factory) -> Sample:
    import soundfile as sf
    from codec.media import ffmpeg_exe
    from encoder.speech import synthesize

    root = tmp_path_factory.mktemp("review")
    folder = root / "programme"
    folder.mkdir()
    rng = np.random.default_rng(7)
    n = DURATION_MS * RATE // 1000
    t = np.arange(n) / RATE
    mix = (0.02 * np.sin(2 * np.pi * 110 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.3 * t))).astype(np.float32)
    mix += rng.normal(0, 0.004, n).astype(np.float32)
    for k, (at, text, _, _) in enumerate(LINES):
        sp = synthesize(text, voice="fr", rate=160 + 15 * k, sample_rate=RATE)
        x = np.asarray(sp.samples, np.float32).reshape(-1)
        i = at * RATE // 1000
        x = x[: n - i]
        mix[i:i + len(x)] += 0.5 * x / max(1e-6, float(np.max(np.abs(x))))
    wav = root / "speech.wav"
    sf.write(wav, np.clip(mix, -1, 1), RATE)
    programme = folder / "prog.mp4"
    subprocess.run([ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "lavfi",
                    "-i", f"color=c=0x203060:s=128x72:r=25:d={DURATION_MS / 1000}", "-i", str(wav),
                    "-shortest", "-c:v", "libx264", "-preset", "ultrafast", "-c:a", "aac", "-b:a", "96k",
                    str(programme)], check=True, timeout=120)
    subs = folder / "prog.srt"
    subs.write_text("".join(f"{k + 1}\n{_srt_time(a)} --> {_srt_time(b)}\n{text}\n\n"
                            for k, (_, text, a, b) in enumerate(LINES)), "utf-8")
    outside = root / "secret.txt"
    outside.write_text("not for the page\n")
    return Sample(folder, programme, subs, outside)


@pytest.fixture(scope="session")
def audio(sample):
    from encoder.review import Programme
    return Programme.decode(sample.programme)


@pytest.fixture(scope="session")
def renderers():
    """The product's renderer as the command passes it (key pictures, previews)."""
    from cuecast.commands.review import renderer_callables
    return renderer_callables()


@pytest.fixture
def server(sample, audio, renderers, tmp_path):
    """A review server on a free loopback port, the session timed by the duration model, a fresh lexicon."""
    from encoder.review import ReviewServer, ReviewSession
    session = ReviewSession(sample.programme, sample.subs, tmp_path / "user.lexicon.tsv")
    srv = ReviewServer(session, audio, *renderers, port=0)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    yield srv
    srv.shutdown()
    srv.server_close()
    th.join(5)
