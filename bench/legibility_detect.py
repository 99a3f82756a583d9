"""Reads LPC keys off pictures of a cuer, with an independent detector (mediapipe).

Runs in the separate environment made by ``bench/legibility_env.sh`` (mediapipe
0.10.21 pins numpy < 2); it imports nothing from cuecast and never sees the
models, the joint angles or the markers: only PNG files.

    build/venv-mediapipe/bin/python bench/legibility_detect.py manifest.json out.json

manifest.json: {"images": [{"id": ..., "path": ...}, ...]}
out.json: {"results": [{"id", "hand_found", "face_found", "shape", "placement",
                       "features": {...}, "lips": {"gap", "width"}}, ...]}

How a key is read, from the chart alone (``shared/reference/lpc-chart.md``):
- shape: mediapipe's 21 hand landmarks in the image plane; a finger is
  extended when its tip is far from its knuckle compared with its length, the
  thumb when its tip is away from the index knuckle; index and middle are
  "spread" when their directions part; the nearest of the eight chart
  shapes (which fingers are out, and the V of shape 8) wins.
- placement: the reference finger's tip (index for shapes 1 and 6, middle
  otherwise) in a face frame from mediapipe's face mesh (origin between the
  eyes, unit = the distance between the eyes' outer corners), nearest of five
  anatomical anchors taken from the face mesh: the cuer's right mouth corner,
  the chin, the right cheekbone, the throat below the chin, and the side
  (beside the right jaw, off the face).
The detector looks at the picture upright and turned by +-20 and +-40 degrees
(mediapipe's landmarks depend on how upright a hand is) and keeps the shape
most looks agree on, and the least turned look that gives it for the
placement; when no look finds a hand, it looks again at the picture's
lower-left two thirds, enlarged (where a right hand cues).
"""

from __future__ import annotations

import json
import sys

import numpy as np

# chart shapes: extended (thumb, index, middle, ring, little), spread index-middle (None: either)
SHAPES = {
    1: ((0, 1, 0, 0, 0), None),
    2: ((0, 1, 1, 0, 0), 0),
    3: ((None, 0, 1, 1, 1), None),
    4: ((0, 1, 1, 1, 1), None),
    5: ((1, 1, 1, 1, 1), None),
    6: ((1, 1, 0, 0, 0), None),
    7: ((1, 1, 1, 0, 0), None),
    8: ((0, 1, 1, 0, 0), 1),
}
PLACEMENTS = {1: "side", 2: "mouth", 3: "chin", 4: "cheek", 5: "throat"}

# mediapipe hand landmarks
WRIST, THUMB, INDEX, MIDDLE, RING, LITTLE = 0, (1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16), (17, 18, 19, 20)
# mediapipe face mesh landmarks (the subject's right is the picture's left)
EYE_R_OUT, EYE_L_OUT, NOSE_TIP, MOUTH_R, LOWER_LIP, CHIN, JAW_R, CHEEK_R, FACE_EDGE_R = 33, 263, 1, 61, 17, 152, 172, 50, 234
# the lips: inner contour's middle (upper, lower), the mouth's corners
INNER_UP, INNER_LO, MOUTH_L = 13, 14, 291


def lips(face: np.ndarray) -> dict:
    """The inner-lip gap and the mouth's width, in outer-eye-corner distances (a measure, no threshold)."""
    unit = float(np.linalg.norm(face[EYE_L_OUT] - face[EYE_R_OUT])) + 1e-9
    return {"gap": float(np.linalg.norm(face[INNER_UP] - face[INNER_LO])) / unit,
            "width": float(np.linalg.norm(face[MOUTH_L] - face[MOUTH_R])) / unit}


def _soft(x, lo, hi):
    return float(np.clip((x - lo) / (hi - lo), 0.0, 1.0))


def hand_features(lm: np.ndarray) -> dict:
    """lm: (21, 2) image-plane landmarks (pixels)."""
    palm = np.linalg.norm(lm[MIDDLE[0]] - lm[WRIST]) + 1e-9
    ext = []
    for f in (INDEX, MIDDLE, RING, LITTLE):
        chain = sum(np.linalg.norm(lm[f[i + 1]] - lm[f[i]]) for i in range(3)) + 1e-9
        straight = np.linalg.norm(lm[f[3]] - lm[f[0]]) / chain
        reach = np.linalg.norm(lm[f[3]] - lm[WRIST]) / (np.linalg.norm(lm[f[1]] - lm[WRIST]) + 1e-9)
        ext.append(min(_soft(straight, 0.55, 0.92), _soft(reach, 1.0, 1.45)))
    th_far = np.linalg.norm(lm[THUMB[3]] - lm[INDEX[0]]) / palm
    a = lm[THUMB[3]] - lm[THUMB[1]]
    b = lm[INDEX[0]] - lm[WRIST]
    th_ang = np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-9), -1, 1)))
    thumb = _soft(th_far, 0.45, 0.65) * _soft(th_ang, 15.0, 40.0) ** 0.5   # out: tip over half a palm from the index knuckle
    d1 = lm[INDEX[3]] - lm[INDEX[0]]
    d2 = lm[MIDDLE[3]] - lm[MIDDLE[0]]
    ang = np.degrees(np.arccos(np.clip(d1 @ d2 / (np.linalg.norm(d1) * np.linalg.norm(d2) + 1e-9), -1, 1)))
    tips = np.linalg.norm(lm[INDEX[3]] - lm[MIDDLE[3]]) / palm
    spread = max(_soft(ang, 12.0, 24.0), _soft(tips, 0.55, 0.85))
    return {"extended": [thumb] + ext, "spread": spread, "thumb_far": float(th_far), "thumb_angle": float(th_ang),
            "index_middle_angle": float(ang), "tips": float(tips)}


def classify_shape(f: dict) -> tuple[int, float]:
    e = np.array(f["extended"])
    best, scores = None, {}
    for s, (tmpl, sp) in SHAPES.items():
        cost = 0.0
        for v, t in zip(e, tmpl):
            if t is not None:
                cost += (v - t) ** 2
        if sp is not None:
            cost += 0.8 * (f["spread"] - sp) ** 2
        scores[s] = cost
    order = sorted(scores, key=scores.get)
    best = order[0]
    margin = scores[order[1]] - scores[best]
    return best, float(margin)


def face_frame(face: np.ndarray):
    """Origin between the eyes, x toward the subject's left, y down, unit = outer eye corners' distance."""
    r, l = face[EYE_R_OUT], face[EYE_L_OUT]
    unit = np.linalg.norm(l - r) + 1e-9
    ux = (l - r) / unit
    uy = np.array([-ux[1], ux[0]])
    if uy @ (face[CHIN] - (r + l) / 2) < 0:
        uy = -uy
    o = (r + l) / 2
    to = lambda p: np.array([(p - o) @ ux, (p - o) @ uy]) / unit
    return to


def placement_anchors(face: np.ndarray) -> dict:
    to = face_frame(face)
    chin, nose, mouth = to(face[CHIN]), to(face[NOSE_TIP]), to(face[MOUTH_R])
    jaw, edge, cheek = to(face[JAW_R]), to(face[FACE_EDGE_R]), to(face[CHEEK_R])
    lower = to(face[LOWER_LIP])
    down = chin - nose
    return {
        1: np.array([edge[0] - 0.45, jaw[1] + 0.1]),                  # beside the jaw, off the face
        2: mouth + np.array([-0.08, 0.0]),                              # at the corner of the mouth
        3: 0.45 * lower + 0.55 * chin,                                  # on the chin, below the lip
        4: cheek + np.array([0.0, -0.1]),                               # on the cheekbone
        5: chin + 0.55 * down,                                          # on the throat, below the chin
    }


def classify_placement(tip: np.ndarray, face: np.ndarray) -> tuple[int, float, list]:
    to = face_frame(face)
    t = to(tip)
    anchors = placement_anchors(face)
    d = {p: float(np.linalg.norm(t - a)) for p, a in anchors.items()}
    order = sorted(d, key=d.get)
    return order[0], d[order[1]] - d[order[0]], t.tolist()


#: the picture is also shown turned by these angles (degrees): mediapipe's landmarks depend on how
#: upright the hand is, and the shape most looks agree on is kept
ROTATIONS = (0, 20, -20, 40, -40)


def _looks(hands, img: np.ndarray) -> list:
    """(angle, (21, 2) landmarks in the picture's pixels) for each rotation in which a hand is found."""
    from PIL import Image
    h, w = img.shape[:2]
    im = Image.fromarray(img)
    bg = tuple(int(v) for v in img[0, 0])
    out = []
    for ang in ROTATIONS:
        r = hands.process(np.asarray(im.rotate(ang, resample=Image.BICUBIC, fillcolor=bg)) if ang else img)
        if not r.multi_hand_landmarks:
            continue
        lm = np.array([[p.x * w, p.y * h] for p in r.multi_hand_landmarks[0].landmark])
        # back into the unturned picture (PIL turns counter-clockwise about the centre)
        t = np.radians(ang)
        c, s = np.cos(t), np.sin(t)
        d = lm - (w / 2, h / 2)
        out.append((ang, np.c_[c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]] + (w / 2, h / 2)))
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    manifest, out_path = argv[0], argv[1]
    import mediapipe as mp
    from PIL import Image
    items = json.load(open(manifest, encoding="utf-8"))["images"]
    hands = mp.solutions.hands.Hands(static_image_mode=True, max_num_hands=1, min_detection_confidence=0.3)
    mesh = mp.solutions.face_mesh.FaceMesh(static_image_mode=True, max_num_faces=1, min_detection_confidence=0.3)
    results = []
    for it in items:
        img = np.array(Image.open(it["path"]).convert("RGB"))
        h, w = img.shape[:2]
        res = {"id": it["id"], "hand_found": False, "face_found": False, "shape": None, "placement": None}
        rf = mesh.process(img)
        face = None
        if rf.multi_face_landmarks:
            face = np.array([[p.x * w, p.y * h] for p in rf.multi_face_landmarks[0].landmark])
            res["face_found"] = True
            res["lips"] = lips(face)
        looks = _looks(hands, img)
        if not looks:
            # a second look, closer: the lower-left two thirds, enlarged twice (where a right hand cues)
            y0, x1 = h // 3, 2 * w // 3
            crop = np.array(Image.fromarray(img[y0:, :x1]).resize((2 * x1, 2 * (h - y0)), Image.BICUBIC))
            looks = [(a, np.c_[l[:, 0] / 2, y0 + l[:, 1] / 2]) for a, l in _looks(hands, crop)]
            res["second_look"] = bool(looks)
        lm = None
        if looks:
            votes = [(a, l, classify_shape(hand_features(l))[0]) for a, l in looks]
            shapes = [v[2] for v in votes]
            # the shape most looks agree on; between equals, the one seen least rotated
            best = max(set(shapes), key=lambda s: (shapes.count(s), -min(abs(v[0]) for v in votes if v[2] == s)))
            a, lm, _ = min((v for v in votes if v[2] == best), key=lambda v: abs(v[0]))
            res["votes"] = {str(v[0]): v[2] for v in votes}
        if lm is not None:
            res["hand_found"] = True
            f = hand_features(lm)
            shape, margin = classify_shape(f)
            res.update(shape=shape, shape_margin=margin, features=f)
            if face is not None:
                tip = lm[INDEX[3]] if shape in (1, 6) else lm[MIDDLE[3]]
                p, pm, t = classify_placement(tip, face)
                res.update(placement=p, placement_margin=pm, tip_face=t)
        results.append(res)
    json.dump({"results": results}, open(out_path, "w", encoding="utf-8"), indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
