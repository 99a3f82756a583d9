"""Sample programmes to run the whole chain on, and a sync-test programme.

input:  a programme's name (``PROGRAMMES``), an output folder, a picture size;
output: ``build(name, folder)`` writes
          NAME.mp4 (or .ts)   the programme: a generated moving, textured
                              picture with a lower-third and a clock, 25 fps,
                              H.264; French speech from espeak-ng (several
                              voices and rates) over generated music beds;
          NAME.srt            its subtitles as a broadcaster's file looks:
                              timing off by up to ±400 ms, short lines merged
                              into one cue ("- ... / - ..."), lines broken,
                              hearing-impaired descriptions ("[Musique]"),
                              italics for voices off screen, a credit cue
                              nobody speaks;
          NAME.truth.json     what was really said and when: every utterance
                              with its voice, rate, true start/end and its
                              phonemes' times (ms), the music and the silence
                              stretches — the reference a bench compares with;
        and returns a ``Sample`` describing them.

``sync_programme(path, ...)`` writes a short programme with a white flash in
the picture and a click in every audio track at the same instants, a second
audio language, a subtitle track, chapters and metadata: the test material
for the muxers (flash/click offsets measure audio/video sync).

Everything is deterministic from the names and seeds here, except espeak-ng,
whose timing varies by a few milliseconds between runs (the truth file records
the rendition used).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import tempfile
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from codec.errors import MediaError
from codec.media import ffmpeg_exe

from . import music as music_beds

FPS = 25
SAMPLE_RATE = 48000
SPEECH_RMS_DBFS = -20.0


@dataclass(frozen=True)
class Line:
    """One utterance of a script."""

    speaker: str
    text: str
    voice: str
    rate: int = 160
    pitch: int = 50
    at_ms: int = 0                 # earliest start; the line follows the previous one after gap_ms
    gap_ms: int = 600
    italic: bool = False           # a voice off screen (subtitled in italics)
    merge_next: bool = False       # subtitled in one cue with the next line ("- a / - b")
    pan: float = 0.0               # -1 left .. +1 right
    track: int = 0                 # 0 = the programme's main audio, 1 = the second language


@dataclass(frozen=True)
class Music:
    start_ms: int
    end_ms: int
    level_db: float                # bed level relative to its own peak (0 = full, -20 = under speech)
    label: str | None = None       # a hearing-impaired cue to write, e.g. "[Musique]"


@dataclass(frozen=True)
class Programme:
    name: str
    title: str
    description: str
    duration_ms: int
    lines: tuple[Line, ...]
    music: tuple[Music, ...] = ()
    bed_style: str = "pop"               # a style of cuecast.material.music
    silence: tuple[tuple[int, int], ...] = ()      # stretches of digital silence (the bed is cut)
    container: str = "mp4"                         # "mp4" (H.264 + AAC) or "ts" (H.264 + MP2)
    palette: tuple[tuple[int, int, int], tuple[int, int, int]] = ((20, 40, 90), (90, 140, 200))
    lower_third: dict[str, str] = field(default_factory=dict)   # speaker -> caption under the name
    credit: str | None = None                      # a subtitle cue nobody speaks, at the end
    chapters: tuple[tuple[int, str], ...] = ()
    second_language: str | None = None             # ISO 639-2 of audio track 1
    subtitle_track: bool = False                   # also mux the SRT inside the programme
    seed: int = 1
    srt_crlf_bom: bool = False                     # write the SRT as Windows tools do


_NEWS = "fr+m3"
PROGRAMMES: dict[str, Programme] = {}


def _register(p: Programme) -> Programme:
    PROGRAMMES[p.name] = p
    return p


_register(Programme(
    name="journal", title="Le journal", description="a newsreader over a music bed",
    duration_ms=36000, bed_style="pop", seed=11,
    palette=((14, 30, 70), (70, 120, 190)),
    lower_third={"Paul Lefèvre": "Journal de 20 h"},
    chapters=((0, "Titres"), (14500, "Régions"), (21500, "Sport")),
    music=(Music(0, 4000, 0.0, "[Musique]"), Music(4000, 30000, -22.0), Music(30000, 36000, 0.0)),
    credit="Sous-titrage : Atelier cuecast",
    lines=(
        Line("Paul Lefèvre", "Bonsoir à tous, et bienvenue dans votre journal.", _NEWS, 165, 45, at_ms=4300),
        Line("Paul Lefèvre", "Ce soir, la météo reste capricieuse sur une grande partie du pays.", _NEWS, 170, 45),
        Line("Paul Lefèvre", "Des orages sont attendus dans le sud-ouest dès demain matin.", _NEWS, 170, 45),
        Line("Paul Lefèvre", "À Lyon, les habitants ont découvert la nouvelle ligne de tramway.", _NEWS, 165, 45, gap_ms=900),
        Line("Paul Lefèvre", "Elle relie la gare au quartier de la Confluence en douze minutes.", _NEWS, 170, 45),
        Line("Paul Lefèvre", "En sport, l'équipe de France de handball s'est qualifiée pour la finale.", _NEWS, 175, 45, gap_ms=900),
        Line("Paul Lefèvre", "Merci de nous avoir suivis, et très bonne soirée.", _NEWS, 160, 45, gap_ms=800),
    ),
))

_register(Programme(
    name="dialogue", title="Sur le quai", description="a two-voice dialogue",
    duration_ms=30000, bed_style="piano", seed=23, subtitle_track=True, srt_crlf_bom=True,
    palette=((80, 40, 20), (200, 150, 90)),
    lower_third={"Marie": "la voyageuse", "Julien": "son frère"},
    music=(Music(0, 2500, -6.0, "[Musique douce]"), Music(2500, 26000, -30.0), Music(26000, 30000, -6.0)),
    lines=(
        Line("Marie", "Tu as vu l'heure ? On va rater le train.", "fr+f3", 150, 62, at_ms=2600, pan=-0.3),
        Line("Julien", "Mais non, il part dans vingt minutes.", "fr+m1", 185, 38, gap_ms=350, pan=0.3),
        Line("Marie", "Vingt minutes, avec les bagages, c'est court.", "fr+f3", 150, 62, gap_ms=400, pan=-0.3),
        Line("Julien", "Je porte la grosse valise, tu prends le sac.", "fr+m1", 185, 38, gap_ms=300, pan=0.3),
        Line("Marie", "D'accord.", "fr+f3", 150, 62, gap_ms=450, pan=-0.3, merge_next=True),
        Line("Julien", "Tu as pensé aux billets ?", "fr+m1", 185, 38, gap_ms=200, pan=0.3),
        Line("Marie", "Ils sont dans ma poche. Enfin, je crois.", "fr+f3", 140, 62, gap_ms=500, pan=-0.3),
        Line("Julien", "Tu crois ?", "fr+m1", 190, 38, gap_ms=250, pan=0.3, merge_next=True),
        Line("Marie", "Les voilà ! Allez, on y va.", "fr+f3", 160, 62, gap_ms=300, pan=-0.3),
        Line("Annonce", "Le train pour Marseille partira voie trois.", "fr-be+m7", 135, 50, gap_ms=1200,
             italic=True),
    ),
))

_register(Programme(
    name="magazine", title="Hors du temps", description="music, silence and speech",
    duration_ms=48000, bed_style="ambient", seed=37,
    palette=((20, 70, 40), (140, 190, 120)),
    lower_third={"Anne Roux": "habitante du village"},
    silence=((22500, 26000),),
    music=(Music(0, 8000, 0.0, "[Musique]"), Music(8000, 22500, -24.0), Music(26000, 36000, -120.0),
           Music(36000, 41000, -20.0), Music(41000, 48000, 0.0, "[Musique]")),
    lines=(
        Line("Narrateur", "Au cœur des Alpes, un petit village vit au rythme des saisons.", "fr-ch+m2", 140, 45,
             at_ms=8300, italic=True),
        Line("Narrateur", "L'hiver, la neige recouvre tout, et les chemins se taisent.", "fr-ch+m2", 140, 45,
             italic=True),
        Line("Anne Roux", "Ici, on prend le temps. Le matin, je vais chercher le pain à pied.", "fr+f2", 175, 58,
             at_ms=26100),
        Line("Anne Roux", "Les touristes viennent surtout en été, pour la randonnée.", "fr+f2", 180, 58, gap_ms=500),
        Line("Narrateur", "Un lieu hors du temps, à découvrir absolument.", "fr-ch+m2", 135, 45, at_ms=36500,
             italic=True),
    ),
))

_register(Programme(
    name="journal-ts", title="Le journal (diffusion)",
    description="the newsreader in MPEG-TS: MP2 audio, an English second audio track, a subtitle track",
    duration_ms=30000, bed_style="pop", seed=41, container="ts", second_language="eng", subtitle_track=True,
    palette=((40, 20, 60), (150, 100, 190)),
    lower_third={"Claire Martin": "Édition de la nuit"},
    music=(Music(0, 3000, 0.0, "[Musique]"), Music(3000, 26000, -22.0), Music(26000, 30000, 0.0)),
    lines=(
        Line("Claire Martin", "Bonsoir. Voici les titres de cette édition de la nuit.", "fr+f4", 160, 55, at_ms=3200),
        Line("Claire Martin", "Le parlement a adopté cet après-midi la réforme des transports.", "fr+f4", 175, 55),
        Line("Claire Martin", "À Marseille, le festival de jazz ouvre ses portes jeudi.", "fr+f4", 170, 55, gap_ms=800),
        Line("Claire Martin", "La météo : du soleil sur tout le pays, quelques averses en Bretagne.", "fr+f4", 165,
             55, gap_ms=800),
        Line("Claire Martin", "En football, Lyon s'impose face à Nantes, deux buts à un.", "fr+f4", 170, 55),
        Line("Claire Martin", "Bonne nuit, et à demain.", "fr+f4", 150, 55, gap_ms=900),
        Line("Claire Martin", "Good evening. Here are the headlines of tonight's edition.", "en+f4", 165, 55,
             at_ms=3200, track=1),
        Line("Claire Martin", "Parliament passed the transport reform this afternoon.", "en+f4", 170, 55, track=1),
        Line("Claire Martin", "In Marseille, the jazz festival opens on Thursday.", "en+f4", 170, 55, gap_ms=800,
             track=1),
        Line("Claire Martin", "The weather: sunshine across the country, a few showers in Brittany.", "en+f4", 165,
             55, gap_ms=800, track=1),
        Line("Claire Martin", "In football, Lyon beat Nantes two goals to one.", "en+f4", 170, 55, track=1),
        Line("Claire Martin", "Good night, and see you tomorrow.", "en+f4", 150, 55, gap_ms=900, track=1),
    ),
))


# --- the sound ---------------------------------------------------------------------------------

@dataclass
class Utterance:
    line: Line
    start_ms: int
    end_ms: int
    phonemes: list[tuple[str, int, int]]        # (symbol, start_ms, end_ms), absolute
    samples: np.ndarray = field(repr=False, default=None)
    start_sample: int = 0


def _speak(lines: tuple[Line, ...], sample_rate: int) -> list[Utterance]:
    from encoder.speech import synthesize
    out: list[Utterance] = []
    prev_end = {0: 0, 1: 0}
    for ln in lines:
        sp = synthesize(ln.text, voice=ln.voice, rate=ln.rate, pitch=ln.pitch, sample_rate=sample_rate)
        x = sp.samples
        voiced = [p for p in sp.phonemes if p[0] != "_"]
        first = voiced[0][1] if voiced else 0
        last = voiced[-1][2] if voiced else len(x)
        start_ms = max(ln.at_ms, prev_end[ln.track] + ln.gap_ms)
        s0 = start_ms * sample_rate // 1000 - first        # the first phoneme falls on start_ms
        if s0 < 0:
            x = x[-s0:]
            first += s0
            last += s0
            s0 = 0
        ph = [(sym, (s0 + a) * 1000 // sample_rate, (s0 + b) * 1000 // sample_rate)
              for sym, a, b in sp.phonemes if sym != "_"]
        end_ms = (s0 + last) * 1000 // sample_rate
        out.append(Utterance(ln, start_ms, end_ms, ph, x, s0))
        prev_end[ln.track] = end_ms
    return out


def _level_curve(n: int, sr: int, music: tuple[Music, ...], silence, ramp_ms: int = 400) -> np.ndarray:
    g = np.zeros(n)
    for m in music:
        a, b = m.start_ms * sr // 1000, min(n, m.end_ms * sr // 1000)
        g[a:b] = 10 ** (m.level_db / 20) if m.level_db > -100 else 0.0
    k = max(1, ramp_ms * sr // 1000)
    c = np.concatenate([[0.0], np.cumsum(np.pad(g, (k // 2, k - k // 2 - 1), mode="edge"))])
    g = (c[k:] - c[:-k]) / k                              # a k-sample moving average: smooth ducking
    for a, b in silence:
        g[a * sr // 1000:b * sr // 1000] = 0.0
    return g


def mix(p: Programme, sample_rate: int = SAMPLE_RATE) -> tuple[list[np.ndarray], list[Utterance]]:
    """The programme's audio tracks (float32 (n, 2) each) and the utterances placed in them."""
    n = p.duration_ms * sample_rate // 1000
    utts = _speak(p.lines, sample_rate)
    for u in utts:
        if u.end_ms > p.duration_ms - 500:
            raise ValueError(f"{p.name}: the script runs past the programme's end ({u.end_ms} ms)")
    music = music_beds.music(p.duration_ms, sample_rate, p.bed_style, seed=p.seed).astype(np.float64)[:n]
    gain = _level_curve(n, sample_rate, p.music, p.silence)
    tracks = []
    target = 10 ** (SPEECH_RMS_DBFS / 20)
    for t in range(2 if p.second_language else 1):
        y = music * gain[:, None]
        for u in utts:
            if u.line.track != t:
                continue
            x = u.samples.astype(np.float64)
            rms = np.sqrt(np.mean(x[np.abs(x) > 1e-4] ** 2)) if np.any(np.abs(x) > 1e-4) else 1.0
            x = x * (target / rms)
            a = u.start_sample
            b = min(n, a + len(x))
            left, right = math.cos((u.line.pan + 1) * math.pi / 4), math.sin((u.line.pan + 1) * math.pi / 4)
            y[a:b, 0] += x[:b - a] * left * math.sqrt(2)
            y[a:b, 1] += x[:b - a] * right * math.sqrt(2)
        for a, b in p.silence:
            y[a * sample_rate // 1000:b * sample_rate // 1000] = 0.0
        peak = np.max(np.abs(y))
        if peak > 0.89:                                   # keep 1 dB below full scale
            y *= 0.89 / peak
        tracks.append(y.astype(np.float32))
    return tracks, utts


# --- the subtitles -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Cue:
    start_ms: int
    end_ms: int
    text: str
    utterances: tuple[int, ...] = ()      # indices into the truth's utterances (none: not spoken)


def _wrap(text: str, width: int = 38) -> str:
    return "\n".join(textwrap.wrap(text, width, break_on_hyphens=False)) if len(text) > width else text


def subtitles(p: Programme, utts: list[Utterance], seed: int | None = None) -> list[Cue]:
    """The main track's cues with a broadcaster's imperfections (see the module's doc)."""
    rng = np.random.default_rng(p.seed * 7919 if seed is None else seed)
    cues: list[Cue] = []
    main = [(i, u) for i, u in enumerate(utts) if u.line.track == 0]
    k = 0
    while k < len(main):
        i, u = main[k]
        group = [(i, u)]
        while group[-1][1].line.merge_next and k + 1 < len(main):
            k += 1
            group.append(main[k])
        if len(group) > 1:
            text = "\n".join(f"- {g.line.text}" for _, g in group)
        else:
            text = _wrap(u.line.text)
        if u.line.italic:
            text = f"<i>{text}</i>"
        start = group[0][1].start_ms + int(rng.integers(-400, 401))
        end = group[-1][1].end_ms + int(rng.integers(-400, 401))
        end = max(end, start + 800)
        cues.append(Cue(max(0, start), end, text, tuple(j for j, _ in group)))
        k += 1
    for m in p.music:
        if m.label:
            a = m.start_ms + int(rng.integers(0, 300))
            b = max(a + 1000, m.end_ms - int(rng.integers(0, 400)))
            cues.append(Cue(a, b, m.label))
    if p.credit:
        cues.append(Cue(p.duration_ms - 3000, p.duration_ms - 500, p.credit))
    return sorted(cues, key=lambda c: c.start_ms)


def srt_time(ms: int) -> str:
    """Milliseconds as an SRT time stamp (HH:MM:SS,mmm)."""
    h, r = divmod(ms, 3600000)
    m, r = divmod(r, 60000)
    s, r = divmod(r, 1000)
    return f"{h:02d}:{m:02d}:{s:02d},{r:03d}"


def srt_text(cues: list[Cue]) -> str:
    return "\n".join(f"{n}\n{srt_time(c.start_ms)} --> {srt_time(c.end_ms)}\n{c.text}\n"
                     for n, c in enumerate(cues, 1))


# --- the picture -------------------------------------------------------------------------------

def _font(size: int):
    """DejaVu Sans (it ships with matplotlib and has every French letter), else Pillow's default."""
    from PIL import ImageFont
    try:
        from matplotlib import font_manager
        return ImageFont.truetype(font_manager.findfont("DejaVu Sans", fallback_to_default=True), size)
    except Exception:
        return ImageFont.load_default(size=size)


def _texture(h: int, w: int, palette, rng: np.random.Generator) -> np.ndarray:
    from scipy.ndimage import gaussian_filter
    low = gaussian_filter(rng.random((h, w)), 12, mode="wrap")
    low = (low - low.min()) / (np.ptp(low) or 1.0)
    fine = rng.random((h, w)) * 0.04
    yy, xx = np.mgrid[0:h, 0:w]
    stripes = 0.15 * np.sin(xx / 23.0 + yy / 41.0) + 0.1 * np.sin(yy / 9.0)
    v = np.clip(0.45 * low + fine + stripes + 0.25, 0, 1)[..., None]
    a, b = np.array(palette[0], float), np.array(palette[1], float)
    return (a + (b - a) * v).astype(np.uint8)


def _lower_third(w: int, h: int, name: str, caption: str, colour) -> np.ndarray:
    from PIL import Image, ImageDraw
    bar_h = max(40, h // 7)
    img = Image.new("RGBA", (w, bar_h), (0, 0, 0, 0))
    d = ImageDraw.Draw(img)
    x0 = w // 16
    d.rectangle([x0, 0, int(w * 0.62), bar_h - 1], fill=(250, 250, 250, 225))
    d.rectangle([x0, 0, x0 + max(6, w // 160), bar_h - 1], fill=(*colour, 255))
    d.text((x0 + w // 60, bar_h * 0.08), name, font=_font(max(12, bar_h * 4 // 10)), fill=(20, 20, 30, 255))
    d.text((x0 + w // 60, bar_h * 0.56), caption, font=_font(max(10, bar_h * 3 // 10)), fill=(80, 80, 90, 255))
    return np.asarray(img)


def pictures(p: Programme, utts: list[Utterance], size: tuple[int, int], fps: int = FPS) -> Iterator[np.ndarray]:
    """The programme's frames, rgb24 (h, w, 3): a slowly drifting texture, a moving light,
    the speaker's lower-third while they speak (and a little after), a clock."""
    from PIL import Image, ImageDraw
    w, h = size
    rng = np.random.default_rng(p.seed)
    margin = max(16, w // 10)
    tex = _texture(h + 2 * margin, w + 2 * margin, p.palette, rng)
    thirds = {spk: _lower_third(w, h, spk, cap, p.palette[1]) for spk, cap in p.lower_third.items()}
    third_y = h - h // 5 - max(40, h // 7)
    r = max(8, h // 4)
    yy, xx = np.mgrid[-r:r, -r:r]
    light = np.clip(1 - np.sqrt(xx ** 2 + yy ** 2) / r, 0, 1) ** 2 * 90
    clock_font = _font(max(10, h // 30))
    shows = [(u.start_ms - 300, u.end_ms + 1200, u.line.speaker) for u in utts
             if u.line.track == 0 and u.line.speaker in thirds]
    n = p.duration_ms * fps // 1000
    for k in range(n):
        t = k / fps
        ox = int(margin + margin * 0.9 * math.sin(t * 0.21))
        oy = int(margin + margin * 0.9 * math.sin(t * 0.13 + 1.0))
        f = tex[oy:oy + h, ox:ox + w].astype(np.int16)
        cx = int(w * (0.5 + 0.35 * math.sin(t * 0.5)))
        cy = int(h * (0.35 + 0.15 * math.sin(t * 0.8)))
        y0, y1 = max(0, cy - r), min(h, cy + r)
        x0, x1 = max(0, cx - r), min(w, cx + r)
        f[y0:y1, x0:x1] += light[y0 - (cy - r):y1 - (cy - r), x0 - (cx - r):x1 - (cx - r), None].astype(np.int16)
        frame = np.clip(f, 0, 255).astype(np.uint8)
        ms = k * 1000 // fps
        spk = next((s for a, b, s in shows if a <= ms < b), None)
        if spk is not None:
            lt = thirds[spk]
            reg = frame[third_y:third_y + lt.shape[0]]
            al = lt[..., 3:4].astype(np.uint16)
            reg[:] = ((lt[..., :3] * al + reg * (255 - al)) // 255).astype(np.uint8)
        img = Image.fromarray(frame[: h // 12, w - w // 5:])
        ImageDraw.Draw(img).text((4, 2), f"{ms // 60000:02d}:{ms // 1000 % 60:02d}:{k % fps:02d}",
                                 font=clock_font, fill=(255, 255, 255))
        frame[: h // 12, w - w // 5:] = np.asarray(img)
        yield frame


# --- writing a programme -----------------------------------------------------------------------

@dataclass
class Sample:
    name: str
    media: Path
    srt: Path
    truth: Path
    duration_ms: int
    container: str
    utterances: int
    cues: int

    def to_json(self) -> dict:
        return {k: str(v) if isinstance(v, Path) else v for k, v in self.__dict__.items()}


def _write_wav(path: Path, x: np.ndarray, sr: int) -> None:
    import soundfile as sf
    sf.write(str(path), x, sr, subtype="FLOAT")


def _ffmetadata(path: Path, title: str, chapters, duration_ms: int) -> None:
    esc = lambda s: s.replace("\\", "\\\\").replace("=", "\\=").replace(";", "\\;").replace("#", "\\#")
    lines = [";FFMETADATA1", f"title={esc(title)}", "comment=cuecast sample programme (generated)"]
    for i, (start, name) in enumerate(chapters):
        end = chapters[i + 1][0] if i + 1 < len(chapters) else duration_ms
        lines += ["[CHAPTER]", "TIMEBASE=1/1000", f"START={start}", f"END={end}", f"title={esc(name)}"]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def encode_programme(out: Path, frames: Iterator[np.ndarray], size: tuple[int, int], fps: int,
                     audio: list[np.ndarray], sample_rate: int, *, container: str = "mp4",
                     languages: tuple[str, ...] = ("fra",), srt: Path | None = None,
                     meta: Path | None = None, video_bitrate: str = "2500k", preset: str = "veryfast",
                     audio_codec: str | None = None, audio_bitrate: str | None = None,
                     progress: Callable[[int], None] | None = None) -> None:
    """Encode rgb24 frames and float audio tracks into OUT (atomic: a part file renamed at the end)."""
    from codec.mediawrite import atomic_output
    w, h = size
    with tempfile.TemporaryDirectory(prefix="cuecast-sample-") as td, atomic_output(out) as part:
        td = Path(td)
        args = ["-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-framerate", str(fps), "-i", "pipe:0"]
        for i, x in enumerate(audio):
            wav = td / f"a{i}.wav"
            _write_wav(wav, x, sample_rate)
            args += ["-i", str(wav)]
        maps = ["-map", "0:v"] + sum((["-map", f"{i + 1}:a"] for i in range(len(audio))), [])
        n_in = 1 + len(audio)
        if srt is not None:
            args += ["-i", str(srt)]
            maps += ["-map", f"{n_in}:s"]
            n_in += 1
        if meta is not None:
            args += ["-i", str(meta)]
            maps += ["-map_metadata", str(n_in), "-map_chapters", str(n_in)]
            n_in += 1
        ac = audio_codec or ("mp2" if container == "ts" else "aac")
        ab = audio_bitrate or ("192k" if ac == "mp2" else "128k")
        opts = ["-c:v", "libx264", "-preset", preset, "-b:v", video_bitrate, "-maxrate", video_bitrate,
                "-bufsize", video_bitrate, "-pix_fmt", "yuv420p", "-g", str(2 * fps),
                "-c:a", ac, "-b:a", ab, "-ar", str(sample_rate)]
        for i, lang in enumerate(languages[:len(audio)]):
            opts += [f"-metadata:s:a:{i}", f"language={lang}"]
        if len(audio) > 1:
            opts += ["-disposition:a:0", "default", "-disposition:a:1", "0"]
        if srt is not None:
            opts += ["-c:s", "srt" if container in ("ts", "mkv") else "mov_text", "-metadata:s:s:0", "language=fra"]
        fmt = {"mp4": "mp4", "ts": "mpegts", "mkv": "matroska", "mov": "mov"}[container]
        if fmt == "mp4":
            opts += ["-movflags", "+faststart"]
        cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *args, *maps, *opts, "-f", fmt, str(part)]
        err = tempfile.TemporaryFile()
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=err, stdout=subprocess.DEVNULL)
        try:
            for _k, f in enumerate(frames):
                proc.stdin.write(memoryview(np.ascontiguousarray(f)).cast("B"))
                if progress is not None:
                    progress(1)
            proc.stdin.close()
        except BrokenPipeError:
            pass
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        rc = proc.wait()
        if rc != 0:
            err.seek(0)
            tail = err.read().decode("utf-8", "replace").strip().splitlines()[-3:]
            raise MediaError(f"{out}: encoding the sample failed: {' / '.join(tail)}")


def build(name: str, folder: str | os.PathLike, size: tuple[int, int] = (1280, 720),
          progress: Callable[[int], None] | None = None, preset: str = "veryfast") -> Sample:
    """Write the sample programme NAME (with its SRT and truth file) into FOLDER."""
    if name not in PROGRAMMES:
        raise KeyError(name)
    p = PROGRAMMES[name]
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tracks, utts = mix(p, SAMPLE_RATE)
    cues = subtitles(p, utts)
    srt = folder / f"{name}.srt"
    text = srt_text(cues)
    if p.srt_crlf_bom:
        srt.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode("utf-8"))
    else:
        srt.write_text(text, encoding="utf-8")
    media = folder / f"{name}.{p.container}"
    with tempfile.TemporaryDirectory(prefix="cuecast-meta-") as td:
        meta = Path(td) / "meta.txt"
        _ffmetadata(meta, p.title, p.chapters, p.duration_ms)
        langs = ("fra", p.second_language) if p.second_language else ("fra",)
        encode_programme(media, pictures(p, utts, size), size, FPS, tracks, SAMPLE_RATE,
                         container=p.container, languages=langs, srt=srt if p.subtitle_track else None,
                         meta=meta, progress=progress, preset=preset)
    truth = folder / f"{name}.truth.json"
    doc = {
        "name": p.name, "title": p.title, "description": p.description, "duration_ms": p.duration_ms,
        "media": media.name, "subtitles": srt.name, "container": p.container,
        "picture": {"width": size[0], "height": size[1], "fps": FPS},
        "audio": {"sample_rate": SAMPLE_RATE, "tracks": list(langs)},
        "utterances": [{"track": u.line.track, "speaker": u.line.speaker, "voice": u.line.voice,
                        "rate": u.line.rate, "pitch": u.line.pitch, "text": u.line.text,
                        "start_ms": u.start_ms, "end_ms": u.end_ms,
                        "phonemes": [list(x) for x in u.phonemes]} for u in utts],
        "cues": [{"start_ms": c.start_ms, "end_ms": c.end_ms, "text": c.text, "utterances": list(c.utterances)}
                 for c in cues],
        "music": [{"start_ms": m.start_ms, "end_ms": m.end_ms, "level_db": m.level_db} for m in p.music],
        "silence": [list(s) for s in p.silence],
        "chapters": [list(c) for c in p.chapters],
    }
    truth.write_text(json.dumps(doc, ensure_ascii=False, indent=1) + "\n", encoding="utf-8")
    return Sample(name, media, srt, truth, p.duration_ms, p.container, len(utts), len(cues))


def frames_in(name: str) -> int:
    return PROGRAMMES[name].duration_ms * FPS // 1000


# --- a sync-test programme for the muxers ------------------------------------------------------

def sync_events(duration_ms: int, fps: int = FPS) -> list[int]:
    """Flash/click instants: on frame boundaries, irregular, away from both ends."""
    out, t, k = [], 700, 0
    while t < duration_ms - 500:
        out.append(t // (1000 // fps) * (1000 // fps))
        t += 1100 + 360 * (k % 3)
        k += 1
    return out


def sync_programme(path: str | os.PathLike, duration_ms: int = 6000, size: tuple[int, int] = (320, 240),
                   fps: int = FPS, sample_rate: int = SAMPLE_RATE, *, audio_codec: str | None = None,
                   audio_bitrate: str | None = None, second_audio: bool = True, subtitles_track: bool = True,
                   chapters: bool = True, seed: int = 5) -> list[int]:
    """Write a flash/click programme at PATH (container from the extension); return the event times (ms).

    Picture: a noisy grey texture, pure white on each event's frame. Sound: noise at about -40 dBFS
    (stereo, track 0) or a tone bed (mono, track 1), with a 3 ms click (a 3 kHz burst at -6 dBFS)
    starting on each event's sample.
    """
    path = Path(path)
    container = {".mp4": "mp4", ".ts": "ts", ".mkv": "mkv", ".mov": "mov"}[path.suffix.lower()]
    rng = np.random.default_rng(seed)
    events = sync_events(duration_ms, fps)
    n = duration_ms * sample_rate // 1000
    click_n = 3 * sample_rate // 1000
    tt = np.arange(click_n) / sample_rate
    click = 0.5 * np.sin(2 * np.pi * 3000 * tt) * np.hanning(click_n * 2)[click_n:] ** 0.3
    a0 = rng.normal(0, 0.01, (n, 2))
    a1 = (0.02 * np.sin(2 * np.pi * 220 * np.arange(n) / sample_rate))[:, None] + rng.normal(0, 0.005, (n, 1))
    for e in events:
        s = e * sample_rate // 1000
        a0[s:s + click_n] += click[:, None]
        a1[s:s + click_n] += click[:, None]
    audio = [a0.astype(np.float32)] + ([a1.astype(np.float32)] if second_audio else [])
    w, h = size
    flash_frames = {e * fps // 1000 for e in events}
    base = rng.integers(40, 120, (h + 64, w + 64), dtype=np.uint8)

    def frames():
        for k in range(duration_ms * fps // 1000):
            if k in flash_frames:
                f = np.full((h, w, 3), 255, np.uint8)
            else:
                o = k % 64
                g = base[o:o + h, o:o + w]
                f = np.repeat(g[..., None], 3, axis=2)
            yield f

    with tempfile.TemporaryDirectory(prefix="cuecast-sync-") as td:
        td = Path(td)
        srt = None
        if subtitles_track:
            srt = td / "s.srt"
            srt.write_text(srt_text([Cue(e, e + 400, f"Top {i + 1}") for i, e in enumerate(events)]),
                           encoding="utf-8")
        meta = td / "meta.txt"
        chs = [(0, "Début"), (duration_ms // 2, "Milieu")] if chapters else []
        _ffmetadata(meta, "Essai de synchronisation", chs, duration_ms)
        encode_programme(path, frames(), size, fps, audio, sample_rate, container=container,
                         languages=("fra", "eng"), srt=srt, meta=meta, video_bitrate="600k",
                         preset="ultrafast", audio_codec=audio_codec, audio_bitrate=audio_bitrate)
    return events


def flash_times(frames: Iterator[np.ndarray], fps: int | float = FPS, start_ms: int = 0) -> list[int]:
    """Times (ms) of frames much brighter than the median picture (the flashes)."""
    means = np.array([float(f.mean()) for f in frames])
    if not len(means):
        return []
    thr = (np.median(means) + 255) / 2
    idx = np.flatnonzero(means > thr)
    return [int(start_ms + round(i * 1000 / fps)) for i in idx]


def click_times(x: np.ndarray, sample_rate: int, start_ms: int = 0) -> list[float]:
    """Onsets (ms, fractional) of the clicks: where the high-passed envelope first crosses half its peak."""
    from scipy.signal import butter, sosfiltfilt
    y = x.mean(axis=1) if x.ndim == 2 else x
    sos = butter(4, 2000, "highpass", fs=sample_rate, output="sos")
    e = np.abs(sosfiltfilt(sos, y.astype(np.float64)))
    thr = 0.5 * np.max(e) if len(e) else 0
    above = np.flatnonzero(e > thr)
    out = []
    last = -10 ** 9
    for i in above:
        if i - last > sample_rate // 5:
            out.append(start_ms + i * 1000 / sample_rate)
        last = i
    return out


def sync_offsets(path: str | os.PathLike) -> np.ndarray:
    """Click time minus flash time (ms) at each event of a ``sync_programme``, in programme time."""
    from codec.probe import probe
    from codec.mediaread import read_audio, video_frames
    info = probe(path)
    base = info.start_ms or 0
    v, a = info.video_stream(0), info.audio_stream(0)
    flashes = flash_times(video_frames(path, pix_fmt="gray", info=info), v.frame_rate, (v.start_ms or 0) - base)
    au = read_audio(path, info=info)
    clicks = click_times(au.samples, au.sample_rate, (a.start_ms or 0) - base)
    if len(flashes) != len(clicks) or len(clicks) < 3:
        raise MediaError(f"{path}: {len(flashes)} flashes and {len(clicks)} clicks; a sync programme has "
                         f"as many of each, at least 3")
    return np.array(clicks) - np.array(flashes)
