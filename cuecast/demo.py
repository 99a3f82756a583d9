"""`make demo`: mark a sample programme, decode it back, and show the cued picture.

    python -m cuecast.demo [--sample short|journal|dialogue|magazine] [--out out/demo]

1. builds the sample programme if it is missing (``cuecast.material.programmes``;
   the default ``short`` is a 16 s newsreader over a music bed, 640x360, made
   here so that the demo runs in a few minutes on two cores);
2. ``cuecast encode`` with both carriers (x264 ``veryfast``);
3. ``cuecast decode`` onto the marked programme (the cuer bottom right);
4. writes a contact sheet of cued frames, and prints where everything is.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: the demo's own short programme (and the tests'): a newsreader over a music bed,
#: a hearing-impaired description, loose cue times, a credit nobody speaks
SHORT = "short"


def short_programme(name: str = SHORT, seconds: int = 16, lines: int = 3):
    """A Programme of ``seconds`` s with the first ``lines`` lines (3 need 16 s, 2 need 10 s)."""
    from cuecast.material.programmes import Line, Music, Programme
    voice = "fr+m3"
    script = (
        Line("Paul Lefèvre", "Bonsoir à tous, et bienvenue dans votre journal.", voice, 165, 45, at_ms=2200),
        Line("Paul Lefèvre", "Ce soir, la météo reste capricieuse sur une grande partie du pays.", "fr+f3", 175, 50),
        Line("Paul Lefèvre", "Des orages sont attendus dans le sud-ouest dès demain matin.", voice, 150, 45,
             gap_ms=700),
    )[:lines]
    d = seconds * 1000
    return Programme(name=name, title="Le flash", description="a short newsreader over a music bed",
                     duration_ms=d, bed_style="pop", seed=7, palette=((14, 30, 70), (70, 120, 190)),
                     lower_third={"Paul Lefèvre": "Flash de 20 h"},
                     music=(Music(0, 2000, 0.0, "[Musique]"), Music(2000, d - 1500, -22.0), Music(d - 1500, d, 0.0)),
                     lines=script)


def build_sample(name: str, folder: Path, size=(640, 360), progress=None):
    """Build sample NAME into FOLDER (the short one is registered for the call)."""
    from cuecast.material import programmes
    added = False
    if name == SHORT and SHORT not in programmes.PROGRAMMES:
        programmes.PROGRAMMES[SHORT] = short_programme()
        added = True
    try:
        return programmes.build(name, folder, size=size, progress=progress)
    finally:
        if added:
            programmes.PROGRAMMES.pop(SHORT, None)


def contact_sheet(video: Path, out_png: Path, times_ms, cols: int = 3, width: int = 480) -> Path:
    """Frames of VIDEO at ``times_ms``, scaled to ``width``, in a grid with their times."""
    from PIL import Image, ImageDraw
    from codec.mediaread import video_frames
    imgs = []
    for t in times_ms:
        for f in video_frames(video, pix_fmt="rgb24", start_ms=int(t), duration_ms=200):
            im = Image.fromarray(f)
            h = im.height * width // im.width
            im = im.resize((width, h))
            ImageDraw.Draw(im).text((8, h - 18), f"{t / 1000:.1f} s", fill=(255, 255, 0))
            imgs.append(im)
            break
    if not imgs:
        raise RuntimeError(f"{video}: no frames to put on a contact sheet")
    rows = -(-len(imgs) // cols)
    w, h = imgs[0].size
    sheet = Image.new("RGB", (cols * w, rows * h), (0, 0, 0))
    for i, im in enumerate(imgs):
        sheet.paste(im, ((i % cols) * w, (i // cols) * h))
    out_png.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(out_png)
    return out_png


def main(argv: list[str] | None = None) -> int:
    from cuecast.cli import main as cli_main
    ap = argparse.ArgumentParser(prog="python -m cuecast.demo", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sample", default=SHORT, help="sample programme (default: short, 16 s)")
    ap.add_argument("--out", default=str(ROOT / "out" / "demo"), help="folder for the results (default out/demo)")
    ap.add_argument("--size", default="640x360", help="picture size of a sample built here (default 640x360)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    w, h = (int(v) for v in a.size.split("x"))
    t0 = time.monotonic()
    folder = out / "samples"
    ext = "ts" if a.sample == "journal-ts" else "mp4"
    media, srt = folder / f"{a.sample}.{ext}", folder / f"{a.sample}.srt"
    if not media.is_file() or not srt.is_file():
        print(f"cuecast demo: building the sample programme {a.sample!r} ({w}x{h}) ...", file=sys.stderr)
        s = build_sample(a.sample, folder, (w, h))
        media, srt = Path(s.media), Path(s.srt)
    marked = out / f"{a.sample}.cs.mp4"
    cued = out / f"{a.sample}.cued.mp4"
    score = out / f"{a.sample}.decoded-score.json"
    print(f"cuecast demo: encoding {media.name} (audio and video carriers) ...", file=sys.stderr)
    rc = cli_main(["encode", str(media), "--subs", str(srt), "-o", str(marked), "--carriers", "audio,video",
                   "--video-preset", "veryfast"])
    if rc:
        return rc
    print(f"cuecast demo: decoding {marked.name} and drawing the cuer ...", file=sys.stderr)
    rc = cli_main(["decode", str(marked), "-o", str(cued), "--score", str(score)])
    if rc:
        return rc
    from codec.score import Score
    sc = Score.load(score)
    speech = [k.placement_target_ms for k in sc.keys if k.kind != "rest"]
    if speech:
        n = 6
        lo, hi = speech[0], speech[-1]
        times = [lo + (hi - lo) * i // (n - 1) for i in range(n)]
    else:
        times = [1000 * i for i in range(6)]
    sheet = contact_sheet(cued, out / f"{a.sample}.contact.png", times)
    print(f"\ncuecast demo done in {time.monotonic() - t0:.0f} s:\n"
          f"  programme      {media}\n  subtitles      {srt}\n  marked         {marked}\n"
          f"  cued programme {cued}\n  decoded score  {score}\n  contact sheet  {sheet}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
