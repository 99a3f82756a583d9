"""The mouth's opening, measured on the rendered picture alone (dark pixels between the lips)."""

import numpy as np
import pytest

from decoder.render import drive, face
from decoder.render.renderer import composite
from decoder.render.sheets import mouth_camera


def _dark_mouth(img: np.ndarray) -> np.ndarray:
    """Pixels of the mouth's inside: dark and reddish (the lips and the skin are light)."""
    rgb = img[..., :3].astype(int)
    lum = rgb @ np.array([299, 587, 114]) // 1000
    return (lum < 70) & (rgb[..., 0] >= rgb[..., 2])


@pytest.fixture(scope="module")
def mouths(renderer):
    cam = mouth_camera()
    out = {}
    for sym in ("a", "i", "u", "o", "p", "b", "m"):
        m = drive.mouth_markers(sym)
        out[sym] = (composite(renderer.render(m, None, camera=cam)), m)
    return out


def _height_mm(mask: np.ndarray, renderer) -> float:
    """Tallest column of the dark region, in mm at the mouth (the camera frames field_mm of height)."""
    cols = mask.sum(0)
    return float(cols.max()) * mouth_camera().field_mm / renderer.height


def test_the_open_vowels_show_the_inside_of_the_mouth_and_pbm_do_not(mouths, renderer):
    area = {s: _dark_mouth(img).sum() for s, (img, _) in mouths.items()}
    for closed in ("p", "b", "m"):
        assert area[closed] < 0.15 * area["a"], (closed, area)
    assert area["a"] > area["o"] > area["u"] > area["p"]
    assert area["a"] > area["i"] > area["p"]


def test_the_opening_seen_follows_the_lips_gap(mouths, renderer):
    seen, gaps = [], []
    for sym in ("a", "o", "i", "u"):
        img, m = mouths[sym]
        h = _height_mm(_dark_mouth(img), renderer)
        r = face.to_render(m)
        gap = r[face.IDX["inner_up_c"], 1] - r[face.IDX["inner_lo_c"], 1]
        # the teeth and the tongue hide part of the gap, never more is seen than is open
        assert 0.45 * gap < h < gap + 1.5, (sym, h, gap)
        seen.append(h)
        gaps.append(gap)
    assert np.argsort(seen).tolist() == np.argsort(gaps).tolist()


def test_rounded_vowels_are_narrower_than_spread_ones(mouths):
    def width(img):
        rgb = img[..., :3].astype(int)
        lips = (rgb[..., 0] > rgb[..., 1] + 55)            # the red of the lips
        cols = np.where(lips.any(0))[0]
        return cols.max() - cols.min()
    assert width(mouths["u"][0]) < 0.85 * width(mouths["i"][0])
    assert width(mouths["o"][0]) < width(mouths["i"][0])
