"""`make demo`: the front end over the bundled sample subtitles (the cue score)."""

from __future__ import annotations

import sys
from pathlib import Path

from cuecast.cli import main as cli_main

SAMPLE = Path(__file__).resolve().parent.parent / "samples" / "journal.srt"


def main(argv: list[str] | None = None) -> int:
    path = Path(argv[0]) if argv else SAMPLE
    print(f"cuecast demo: cues of {path}", file=sys.stderr)
    return cli_main(["cues", "--subs", str(path)])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
