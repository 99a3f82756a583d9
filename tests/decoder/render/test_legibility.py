"""The independent detector reads keys off rendered pictures (the full sweep is in bench/bench_render.py).

Needs the mediapipe venv made by ``bench/legibility_env.sh`` (build/venv-mediapipe);
skipped, with the command to make it, when it is not there.
"""

import json
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
PY = ROOT / "build" / "venv-mediapipe" / "bin" / "python"
KEYS = ((1, 1), (2, 2), (8, 3), (4, 4), (1, 5), (5, 1))


@pytest.mark.skipif(not PY.exists(), reason="no mediapipe venv: run `bash bench/legibility_env.sh` to make it")
def test_the_detector_reads_shape_and_placement_from_the_picture_alone(tmp_path):
    from PIL import Image
    from decoder.render import sheets
    from decoder.render.renderer import Renderer, composite
    r = Renderer((360, 360))
    items = []
    for s, p in KEYS:
        path = tmp_path / f"k{s}{p}.png"
        Image.fromarray(composite(sheets.key_picture(r, s, p))).save(path)
        items.append({"id": f"{s}{p}", "path": str(path)})
    (tmp_path / "m.json").write_text(json.dumps({"images": items}))
    subprocess.run([str(PY), str(ROOT / "bench" / "legibility_detect.py"), str(tmp_path / "m.json"),
                    str(tmp_path / "o.json")], check=True, capture_output=True, timeout=240)
    got = {x["id"]: x for x in json.loads((tmp_path / "o.json").read_text())["results"]}
    placements = sum(got[f"{s}{p}"]["placement"] == p for s, p in KEYS)
    shapes = sum(got[f"{s}{p}"]["shape"] == s for s, p in KEYS)
    assert placements == len(KEYS), got
    assert shapes >= len(KEYS) - 1, got
