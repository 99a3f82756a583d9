"""The review page: a broadcast engineer checks and corrects the cues before a programme goes out.

    from encoder.review import ReviewSession, ReviewServer, Programme
    audio = Programme.decode("journal.mp4")
    s = ReviewSession("journal.mp4", "journal.srt", audio=audio)
    ReviewServer(s, audio, render_key, render_preview, port=8765).serve_forever()

Modules: ``session`` (cues, flags, keys, score, the lexicon editor),
``audio`` (the programme's sound decoded once: playback WAV, waveform peaks),
``server`` (the loopback HTTP server and its JSON API), ``static/`` (the page).
The drawing callables come from the command (``cuecast/commands/review.py``),
which builds them on ``decoder.render``: this package imports no decoder code.
"""

from .audio import Programme
from .server import HOST, ReviewServer
from .session import ReviewSession

__all__ = ["HOST", "Programme", "ReviewServer", "ReviewSession"]
