"""Face sheets and mosaics: the homography against the pinhole projection, a checkerboard seen
straight on mapped back onto the face grid, best GSD winning, the coverage outline's
orientation, and the sheets a synthetic run folder gets."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from core.camera import CameraIntrinsics
from executive.report.inspection import load_run
from executive.report.mosaic import MosaicParams, blend, face_mosaic, warp_view, write_mosaics
from mapping.coverage import CaptureView, FaceSurface
from mapping.face_sheet import (
    face_to_image_homography,
    mask_to_sheet,
    sheet_depth,
    sheet_for_face,
    sheet_to_image_homography,
    sight_blocked,
)

K = CameraIntrinsics(500.0, 500.0, 319.5, 239.5, 640, 480)
# face 2 (-x) of a 1 m box centred at x = 0.5: the plane x = 0, seen from -x; along = +y
FACE = FaceSurface(1, 2, (0.0, 0.0), (-1.0, 0.0), 1.0, 0.0, 1.0)


def cam_facing_plus_x(x: float, y: float, z: float) -> np.ndarray:
    """Camera at (x, y, z) looking along +x, level: image right = -y, image down = -z."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T[:3, 3] = (x, y, z)
    return T


def checker(s: np.ndarray, z: np.ndarray, square_m: float = 0.1) -> np.ndarray:
    return ((np.floor(s / square_m) + np.floor(z / square_m)) % 2 * 255).astype(np.uint8)


def render(face: FaceSurface, T: np.ndarray, K: CameraIntrinsics, texture, bg: int = 0):
    """Ray-cast the textured face into the camera: (H, W, 3) uint8."""
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(float)
    d_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], axis=-1)
    d = d_cam @ T[:3, :3].T
    t = T[:3, 3]
    n = np.array([*face.normal_xy, 0.0])
    c = np.array([*face.center_xy, 0.0])
    lam = ((c - t) @ n) / (d @ n)
    p = t + lam[..., None] * d
    s = (p - c) @ np.array([*face.along_xy(), 0.0])
    z = p[..., 2]
    ok = (lam > 0) & (np.abs(s) <= face.width_m / 2) & (z >= face.z0_m) & (z <= face.z1_m)
    img = np.where(ok, texture(s, z), bg).astype(np.uint8)
    return np.repeat(img[..., None], 3, axis=2)


def test_homography_matches_the_pinhole_projection_of_face_points() -> None:
    T = cam_facing_plus_x(-1.3, 0.2, 0.25)
    T[:3, :3] = T[:3, :3] @ cv2.Rodrigues(np.array([-0.3, 0.2, 0.0]))[0]  # tilted and turned
    H = face_to_image_homography(FACE, T, K)
    rng = np.random.default_rng(1)
    s = rng.uniform(-0.5, 0.5, 50)
    z = rng.uniform(0.0, 1.0, 50)
    p = np.stack([np.zeros(50), s, z], axis=1)  # along = +y for this face
    pc = (p - T[:3, 3]) @ T[:3, :3]
    uv = (pc[:, :2] / pc[:, 2:]) * [K.fx, K.fy] + [K.cx, K.cy]
    h = (H @ np.stack([s, z, np.ones(50)])).T
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], uv, atol=1e-9)


def test_sheet_pixels_map_to_image_pixels_by_hand() -> None:
    # 1 m straight in front, f = 500: 2 mm per image pixel, the sheet's own resolution, so the
    # sheet is the image shifted: s = 0.5 - 0.002 (i + 0.5) -> u = 319.5 - 500 s = i + 70, and
    # z = 1 - 0.002 (j + 0.5) -> v = 239.5 - 500 (z - 0.5) = j - 10
    sheet = sheet_for_face(FACE, 0.002)
    assert (sheet.width_px, sheet.height_px) == (500, 500) and not sheet.downsampled
    H = sheet_to_image_homography(sheet, cam_facing_plus_x(-1.0, 0.0, 0.5), K)
    for i, j in ((0, 0), (499, 499), (120, 37)):
        h = H @ [i, j, 1.0]
        assert h[:2] / h[2] == pytest.approx((i + 70, j - 10), abs=1e-9)


def test_checkerboard_seen_straight_on_lands_on_the_face_grid() -> None:
    T = cam_facing_plus_x(-1.0, 0.0, 0.5)
    image = render(FACE, T, K, checker, bg=128)
    sheet = sheet_for_face(FACE, 0.002)
    layer = warp_view(sheet, image, CaptureView(T, K), MosaicParams())
    assert layer is not None
    bgr, imaged = blend(sheet, [layer], math.radians(60))
    # the image spans z 0.02 .. 0.98 (v = j - 10 in 0..479): rows 10..489, every column
    rows = np.flatnonzero(imaged.any(axis=1))
    assert (rows.min(), rows.max()) == (10, 489) and imaged[10:490].all()
    ii, jj = np.meshgrid(np.arange(500), np.arange(500))
    want = checker(0.5 - 0.002 * (ii + 0.5), 1.0 - 0.002 * (jj + 0.5))
    got = bgr[..., 0]
    assert np.array_equal(got[10:490], want[10:490])
    # by hand: pixel (i 10, j 20) is s = 0.479, z = 0.959: squares (4, 9), odd sum -> white;
    # pixel (i 60, j 20) is s = 0.379: squares (3, 9), even -> black
    assert got[20, 10] == 255 and got[20, 60] == 0


def test_best_gsd_wins_where_two_images_overlap() -> None:
    sheet = sheet_for_face(FACE, 0.004)
    near = cam_facing_plus_x(-0.8, 0.0, 0.5)
    far = cam_facing_plus_x(-2.0, 0.0, 0.5)
    layers = []
    for T, grey in ((far, 60), (near, 200)):
        img = np.full((K.height, K.width, 3), grey, np.uint8)
        layer = warp_view(sheet, img, CaptureView(T, K), MosaicParams())
        assert layer is not None
        layers.append(layer)
    bgr, imaged = blend(sheet, layers, math.radians(60))
    # near (0.8 m) shows s, z within 0.64 * 0.8 = 0.512 / 0.384 of the centre; far all of it
    centre = bgr[sheet.height_px // 2, sheet.width_px // 2, 0]
    top = bgr[2, sheet.width_px // 2, 0]  # z = 0.99: only the far camera sees it
    assert (centre, top) == (200, 60) and imaged.all()
    # the far view is 4 mm per pixel: with a 3 mm cap what only it shows stays blank
    _, imaged = blend(sheet, layers, math.radians(60), max_gsd_m=0.003)
    assert not imaged[2].any() and imaged[sheet.height_px // 2, sheet.width_px // 2]


def test_a_camera_behind_or_looking_away_adds_nothing() -> None:
    sheet = sheet_for_face(FACE, 0.004)
    img = np.full((K.height, K.width, 3), 255, np.uint8)
    behind = cam_facing_plus_x(0.5, 0.0, 0.5)  # inside the column, behind the face plane
    assert warp_view(sheet, img, CaptureView(behind, K), MosaicParams()) is None
    away = cam_facing_plus_x(-1.0, 0.0, 0.5)
    away[:3, :3] = away[:3, :3] @ np.diag([-1.0, 1.0, -1.0])  # turned round: looks along -x
    assert (sheet_depth(sheet, away) < 0).all()
    assert warp_view(sheet, img, CaptureView(away, K), MosaicParams()) is None


def test_sheet_is_capped_and_says_so() -> None:
    tall = FaceSurface(1, 0, (0.0, 0.0), (1.0, 0.0), 1.0, 0.0, 4.0)
    sheet = sheet_for_face(tall, 0.002, max_px=1600)
    assert sheet.res_m == pytest.approx(0.0025) and sheet.downsampled
    assert (sheet.width_px, sheet.height_px) == (400, 1600)


def test_coverage_mask_is_drawn_the_way_the_viewer_sees_the_face() -> None:
    # mask row 0 is the floor, column 0 is s = -w/2: the viewer's right (along = viewer's left)
    mask = np.zeros((4, 2), bool)
    mask[0, 0] = True
    sheet = sheet_for_face(FACE, 0.01)  # 100 x 100 px
    m = mask_to_sheet(mask, sheet)
    assert m.shape == (100, 100)
    assert m[99, 99] and not m[0, 0] and m[75:, 50:].all() and not m[:75].any()
    assert not m[:, :50].any()


def test_lines_of_sight_through_another_column_are_blocked() -> None:
    box = [((2.0, 0.0), (1.0, 1.0), 0.0)]  # x 1.5..2.5, y -0.5..0.5 (0.48 after shrinking)
    pts = np.array([[4.0, 0.0], [4.0, 2.0], [1.0, 0.0], [4.0, 0.9]])
    # (4, 2): the line crosses x = 2 at y = 1; (1, 0) is short of it; (4, 0.9): y = 0.45 at
    # x = 2, inside; rotating the box by 45 deg its corner reaches y = 0.68 at x = 2
    assert sight_blocked((0.0, 0.0), pts, box).tolist() == [True, False, False, True]
    turned = [((2.0, 0.0), (1.0, 1.0), math.pi / 4)]
    assert sight_blocked((0.0, 0.0), np.array([[4.0, 1.3]]), turned).tolist() == [True]
    assert sight_blocked((0.0, 0.0), np.array([[4.0, 1.5]]), turned).tolist() == [False]


def _run_folder(tmp_path: Path) -> Path:
    """A one-column run: two images of face 2 (-x) of a 1 x 1 m box at map (1.5, 0), from 1 m
    straight on at heights 0.5 and 1.4 m."""
    box_face = FaceSurface(1, 2, (1.0, 0.0), (-1.0, 0.0), 1.0, 0.0, 2.0)
    (tmp_path / "images" / "C01").mkdir(parents=True)
    recs = []
    for k, z in enumerate((0.5, 1.4)):
        T = cam_facing_plus_x(0.0, 0.0, z)
        img = render(box_face, T, K, checker, bg=90)
        name = f"images/C01/f2_{k:03d}.png"
        cv2.imwrite(str(tmp_path / name), img)
        k_dict = {"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy, "width": 640, "height": 480}
        recs.append(
            {
                "image": name,
                "column": 1,
                "face": 2,
                "t": 10.0 + k,
                "pose": [0.0, 0.0, 0.0],
                "T_map_cam": T.ravel().tolist(),
                "intrinsics": k_dict,
            }
        )
    (tmp_path / "captures.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    col = {"id": 1, "center": [1.5, 0.0], "size": [1.0, 1.0], "yaw": 0.0, "height": 2.0}
    (tmp_path / "map.json").write_text(json.dumps({"columns": [{**col, "n_points": 50}]}))
    summary = {"outcome": "completed", "faces_done": [[1, 2]], "timeline": []}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    return tmp_path


def test_run_folder_gets_one_sheet_per_imaged_face(tmp_path: Path) -> None:
    run = load_run(_run_folder(tmp_path))
    f2 = next(f for f in run.faces if f.face == 2)
    assert f2.height_source.startswith("column points") and f2.surface.height_m == 2.0
    built = face_mosaic(run, f2)
    assert built is not None
    sheet, bgr, imaged, n = built
    assert n == 2 and (sheet.width_px, sheet.height_px) == (500, 1000)
    # the two images span z 0.02..0.98 and 0.92..1.88: rows above 1.88 m (j < 60) are empty
    rows = np.flatnonzero(imaged.any(axis=1))
    assert (rows.min(), rows.max()) == (60, 989)
    ii, jj = np.meshgrid(np.arange(500), np.arange(1000))
    want = checker(0.5 - 0.002 * (ii + 0.5), 2.0 - 0.002 * (jj + 0.5))
    assert (bgr[60:990, :, 0] == want[60:990]).mean() > 0.999
    sheets = write_mosaics(run)
    assert set(sheets) == {"C01_f2"}  # the other faces are in no image
    out = cv2.imread(str(tmp_path / sheets["C01_f2"].path))
    assert out is not None and out.shape[0] > 1000 and out.shape[1] > 500
    assert (tmp_path / sheets["C01_f2"].path).stat().st_size < 400_000
