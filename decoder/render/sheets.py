"""Pictures of the cuer for people: the contact sheet of the keys and the mouth sheet.

input: a Renderer (its size sets each cell's), optional labels;
output: RGB uint8 arrays (and PNG files through ``save_png``).

The contact sheet has one row per hand shape (1-8) and one column per
placement (side, mouth, chin, cheek, throat), plus the rest position, each
cell labelled with the paper's key code (placement first: key 24 = mouth,
shape 4); every
cell is drawn from the reference performer's shape targets and placement
points through ``drive.hand_points``. The mouth sheet shows the visemes of
[a] [i] [u] [o] and of the closed [p b m].
"""

from __future__ import annotations

import numpy as np

from codec import chart
from codec.cuer import faceskel

from . import drive
from .renderer import Renderer, composite
from .scene import BACKGROUND, Camera

SHAPE_LETTERS = {1: "p d ʒ", 2: "k v z", 3: "s ʁ", 4: "b n ɥ", 5: "t m f", 6: "l ʃ ɲ w", 7: "ɡ", 8: "j ŋ"}
PLACEMENT_VOWELS = {1: "a o œ ə", 2: "i ɔ̃ ɑ̃", 3: "ɛ u ɔ", 4: "ɛ̃ ø", 5: "œ̃ y e"}
MOUTH_SET = (("a", "[a]"), ("i", "[i]"), ("u", "[u]"), ("o", "[o]"), ("p", "[p b m]"))


def _font(px: int):
    from PIL import ImageFont
    for name in ("DejaVuSans.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"):
        try:
            return ImageFont.truetype(name, px)
        except OSError:
            continue
    import matplotlib
    from pathlib import Path
    path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
    return ImageFont.truetype(str(path), px)


def _label(img: np.ndarray, text: str, px: int = 13, pos=(6, 4)) -> np.ndarray:
    from PIL import Image, ImageDraw
    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    d.text(pos, text, fill=(30, 36, 44), font=_font(px))
    return np.asarray(im)


def key_picture(r: Renderer, shape: int, placement: int, face=None, camera: Camera | None = None,
                lights=None) -> np.ndarray:
    """RGBA of the cuer holding one key (shape, placement) with a neutral face."""
    fm = drive.face_markers(faceskel.NEUTRAL) if face is None else face
    return r.render(fm, drive.hand_points(shape, placement), camera=camera, lights=lights)


def rest_camera() -> Camera:
    """A wider view that shows the rest position (the fist low, away from the face)."""
    return Camera(target=(-60.0, -120.0, 20.0), field_mm=560.0)


def contact_sheet(r: Renderer, labels: bool = True) -> np.ndarray:
    """8 shapes x 5 placements + the rest position, on a plain background."""
    w, h = r.width, r.height
    pad = 28 if labels else 0
    rows, cols = chart.N_SHAPES, chart.N_PLACEMENTS + 1
    sheet = np.full((pad + rows * h, pad + cols * w, 3), 255, np.uint8)
    for s in range(1, rows + 1):
        for p in range(1, cols):
            cell = composite(key_picture(r, s, p), BACKGROUND)
            if labels:
                cell = _label(cell, f"key {p}{s}: shape {s} · {chart.PLACEMENT_NAMES[p]}", 12)
            y0, x0 = pad + (s - 1) * h, pad + (p - 1) * w
            sheet[y0:y0 + h, x0:x0 + w] = cell
    cell = composite(key_picture(r, 0, 0, camera=rest_camera()), BACKGROUND)
    if labels:
        cell = _label(cell, "key 00: rest (closed fist)", 12)
    sheet[pad:pad + h, pad + (cols - 1) * w:pad + cols * w] = cell
    # grid lines
    for s in range(rows + 1):
        sheet[pad + s * h - (1 if s else 0), pad:] = 255
    for p in range(cols + 1):
        sheet[pad:, pad + p * w - (1 if p else 0)] = 255
    if labels:
        from PIL import Image, ImageDraw
        im = Image.fromarray(sheet)
        d = ImageDraw.Draw(im)
        f = _font(15)
        for p in range(1, cols):
            d.text((pad + (p - 1) * w + 8, 5), f"{p} {chart.PLACEMENT_NAMES[p]}  [{PLACEMENT_VOWELS[p]}]",
                   fill=(20, 20, 20), font=f)
        d.text((pad + (cols - 1) * w + 8, 5), "0 rest", fill=(20, 20, 20), font=f)
        for s in range(1, rows + 1):
            y = pad + (s - 1) * h + h // 2
            d.text((6, y - 8), str(s), fill=(20, 20, 20), font=_font(17))
        sheet = np.asarray(im)
    return sheet


def mouth_camera() -> Camera:
    """Close on the lips."""
    return Camera(target=(0.0, -44.0, 100.0), field_mm=78.0, pitch_deg=2.0)


def mouth_sheet(r: Renderer, labels: bool = True) -> np.ndarray:
    """The visemes of [a] [i] [u] [o] and the closed [p b m], close up, side by side."""
    cells = []
    for sym, name in MOUTH_SET:
        cell = composite(r.render(drive.mouth_markers(sym), None, camera=mouth_camera()), BACKGROUND)
        if labels:
            cell = _label(cell, name, 18)
        cells.append(cell)
    return np.concatenate(cells, 1)


def save_png(img: np.ndarray, path) -> None:
    from PIL import Image
    Image.fromarray(img).save(str(path), optimize=True)
