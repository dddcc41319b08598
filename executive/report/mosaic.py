"""Per-face mosaics: every image that shows a face resampled onto the face plane, into one sheet
per face (``mosaics/C<id>_f<face>.jpg``) an inspector marks defects on.

Each image is warped onto the face's sheet (``mapping.face_sheet``) by the homography from sheet
pixels to image pixels; where images overlap, the one with the finest ground sampling distance at
that pixel wins (views beyond the coverage model's view-angle limit only fill what no other view
shows). The sheet then gets the region the coverage model counts as imaged at the target GSD
outlined in green, the part no image shows hatched grey, a height scale on the left, a width scale
below and a header naming the face, the resolution and where its height came from.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from executive.io.atomic import StorageError, write_bytes_atomic
from executive.report.inspection import FaceReport, InspectionRun
from mapping.coverage import CaptureView, view_gsd
from mapping.face_sheet import (
    SheetGeometry,
    camera_in_front,
    mask_to_sheet,
    sheet_depth,
    sheet_for_face,
    sheet_to_image_homography,
    sight_blocked,
)


@dataclass(frozen=True)
class MosaicParams:
    res_m: float = 0.002
    """Face metres per sheet pixel asked for (2 mm: the target GSD)."""
    max_px: int = 1600
    """Longest side of a sheet; a taller face is drawn coarser (the header says so)."""
    max_gsd_m: float = 0.01
    """Sheet pixels seen only coarser than this (far or grazing views) stay blank: at 1 cm per
    pixel there is nothing left to mark."""
    jpeg_quality: int = 85
    gsd_step_px: int = 8
    """GSD is evaluated every this many sheet pixels and interpolated (it varies smoothly)."""


@dataclass(frozen=True)
class Mosaic:
    """A written sheet and what it shows."""

    path: Path
    """Relative to the run folder."""
    res_m: float
    downsampled: bool
    n_images: int
    imaged_share: float
    """Share of the sheet some image shows."""
    width_px: int
    height_px: int


_SHEET_MARGIN = (64, 26)  # left and bottom margins of the sheet (pixels, for the scales)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_ASCII = {"−": "-", "≤": "<=", "°": " deg", "×": "x", "–": "-", "’": "'"}


def _ascii(text: str) -> str:
    """What OpenCV's Hershey fonts can draw (ASCII only)."""
    for a, b in _ASCII.items():
        text = text.replace(a, b)
    return text.encode("ascii", "replace").decode()


def _wrap(text: str, width_px: int, scale: float) -> list[str]:
    """Words of ``text`` in lines no wider than ``width_px`` at font ``scale``."""
    lines: list[str] = []
    for word in _ascii(text).split():
        trial = f"{lines[-1]} {word}" if lines else word
        if lines and cv2.getTextSize(trial, _FONT, scale, 1)[0][0] <= width_px:
            lines[-1] = trial
        else:
            lines.append(word)
    return lines


Box = tuple[tuple[float, float], tuple[float, float], float]


def warp_view(
    sheet: SheetGeometry,
    image: np.ndarray,
    view: CaptureView,
    p: MosaicParams,
    blockers: Sequence[Box] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """One image on the sheet: ``(bgr (H, W, 3), gsd_m (H, W), angle_rad (H, W))``, gsd inf
    where the image does not show the sheet pixel (outside the frame, behind the camera, or
    hidden by one of the ``blockers``' footprints); None when it shows none of the sheet."""
    if not camera_in_front(sheet.face, view.T_cam):
        return None
    K = view.intrinsics
    h_img, w_img = image.shape[:2]
    if (w_img, h_img) != (K.width, K.height):
        K = K.scaled(w_img, h_img)
    H = sheet_to_image_homography(sheet, view.T_cam, K)
    size = (sheet.width_px, sheet.height_px)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    warped = cv2.warpPerspective(image, H, size, flags=flags, borderMode=cv2.BORDER_CONSTANT)
    inside = cv2.warpPerspective(
        np.full((h_img, w_img), 255, np.uint8),
        H,
        size,
        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
    )
    ok = (inside > 0) & (sheet_depth(sheet, view.T_cam) > 1e-6)
    if not ok.any():
        return None
    xyz, shape = sheet.face_points(p.gsd_step_px)
    # GSD and view angle on a coarse grid, the frame grown so that samples just outside the
    # image still get their value (which the pixels at the image edge interpolate from)
    pad = 4 * p.gsd_step_px * max(sheet.res_m * K.fx, 1.0)
    K_pad = replace(
        K,
        cx=K.cx + pad,
        cy=K.cy + pad,
        width=int(K.width + 2 * pad),
        height=int(K.height + 2 * pad),
    )
    _, gsd, ang = view_gsd(xyz, sheet.face.normal_xy, view.T_cam, K_pad)
    if blockers:
        hidden = sight_blocked(view.T_cam[:2, 3], xyz[:, :2], list(blockers)).reshape(shape)
        ok &= cv2.resize((~hidden).astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(
            bool
        )
        if not ok.any():
            return None
    # the coarse grid is sampled every gsd_step_px pixels: stretched to the sheet
    gsd_c = np.where(np.isfinite(gsd), gsd, 1.0).reshape(shape).astype(np.float32)
    ang_c = ang.reshape(shape).astype(np.float32)
    gsd_f = cv2.resize(gsd_c, size, interpolation=cv2.INTER_LINEAR)
    ang_f = cv2.resize(ang_c, size, interpolation=cv2.INTER_LINEAR)
    return warped, np.where(ok, gsd_f, np.float32(np.inf)), ang_f


def blend(
    sheet: SheetGeometry,
    layers: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    max_view_angle_rad: float,
    max_gsd_m: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Best GSD wins per pixel; a view beyond the angle limit loses to any view within it;
    pixels no view shows at ``max_gsd_m`` or finer stay blank. Returns ``(bgr, imaged (H, W)
    bool)``."""
    out = np.zeros((sheet.height_px, sheet.width_px, 3), np.uint8)
    best = np.full((sheet.height_px, sheet.width_px), np.inf, np.float32)
    for bgr, gsd, ang in layers:
        score = gsd + np.float32(1e3) * (ang > max_view_angle_rad)
        win = (score < best) & (gsd <= max_gsd_m)
        np.copyto(out, bgr, where=win[..., None])
        np.copyto(best, score, where=win)
    return out, np.isfinite(best)


def _hatch(bgr: np.ndarray, where: np.ndarray, spacing_px: int = 16) -> None:
    h, w = where.shape
    jj, ii = np.mgrid[0:h, 0:w]
    lines = ((ii + jj) % spacing_px) < 2
    bgr[where] = (225, 225, 225)
    bgr[where & lines] = (150, 150, 150)


def annotate(
    sheet: SheetGeometry,
    bgr: np.ndarray,
    imaged: np.ndarray,
    covered: np.ndarray | None,
    title: str,
    subtitle: str,
) -> np.ndarray:
    """The sheet with margins: not-imaged part hatched, covered region outlined, scales, header."""
    img = bgr.copy()
    _hatch(img, ~imaged)
    if covered is not None and covered.any():
        contours, _ = cv2.findContours(
            covered.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        cv2.drawContours(img, contours, -1, (40, 200, 40), max(2, sheet.width_px // 250))
    left, bottom = _SHEET_MARGIN
    H, W = sheet.height_px, sheet.width_px
    head = [(line, 0.5) for line in _wrap(title, W + left, 0.5)]
    head += [(line, 0.38) for line in _wrap(subtitle, W + left, 0.38)]
    top = 10 + 18 * len(head) + 8
    canvas = np.full((H + top + bottom, W + left + 8, 3), 255, np.uint8)
    canvas[top : top + H, left : left + W] = img
    cv2.rectangle(canvas, (left - 1, top - 1), (left + W, top + H), (0, 0, 0), 1)
    font, ink = _FONT, (20, 20, 20)
    f = sheet.face
    step = 0.5 if f.height_m > 1.5 else 0.25
    z = math.ceil(f.z0_m / step) * step
    while z <= f.z1_m + 1e-9:
        y = top + int(round((f.z1_m - z) / sheet.res_m))
        cv2.line(canvas, (left - 10, y), (left - 1, y), ink, 1)
        cv2.putText(canvas, f"{z:.1f} m", (2, y + 4), font, 0.4, ink, 1, cv2.LINE_AA)
        z += step
    s_step = 0.25 if f.width_m <= 1.5 else 0.5
    s = 0.0
    while s <= f.width_m + 1e-9:
        x = left + int(round(s / sheet.res_m))
        cv2.line(canvas, (x, top + H), (x, top + H + 6), ink, 1)
        cv2.putText(canvas, f"{s:.2f}", (x - 12, top + H + 20), font, 0.35, ink, 1, cv2.LINE_AA)
        s += s_step
    for k, (line, scale) in enumerate(head):
        cv2.putText(canvas, line, (4, 22 + 18 * k), font, scale, ink, 1, cv2.LINE_AA)
    return canvas


def face_mosaic(
    run: InspectionRun, fr: FaceReport, p: MosaicParams | None = None
) -> tuple[SheetGeometry, np.ndarray, np.ndarray, int] | None:
    """The blended sheet of one face from the map-frame views: ``(sheet, bgr, imaged, n_images)``,
    None when no image shows the face."""
    p = p or MosaicParams()
    sheet = sheet_for_face(fr.surface, p.res_m, p.max_px)
    blockers = [(c.center_xy, c.size, c.yaw_rad) for c in run.columns if c.id != fr.column_id]
    layers = []
    for i in fr.view_indices:
        view = run.views_map[i]
        if view is None or not view.sharp:
            continue
        image = cv2.imread(str(run.folder / str(run.records[i]["image"])), cv2.IMREAD_COLOR)
        if image is None:
            continue
        layer = warp_view(sheet, image, view, p, blockers)
        if layer is not None:
            layers.append(layer)
    if not layers:
        return None
    bgr, imaged = blend(sheet, layers, run.params.max_view_angle_rad, p.max_gsd_m)
    return sheet, bgr, imaged, len(layers)


def write_mosaics(run: InspectionRun, p: MosaicParams | None = None) -> dict[str, Mosaic]:
    """Write ``mosaics/<face key>.jpg`` for every face some image shows; keyed by face key."""
    p = p or MosaicParams()
    out: dict[str, Mosaic] = {}
    for fr in run.faces:
        try:
            built = face_mosaic(run, fr, p)
        except StorageError:
            raise
        except Exception as exc:  # one bad image or pose costs its sheet, not the report
            run.notes.append(f"No sheet for {fr.key}: {type(exc).__name__}: {exc}")
            continue
        if built is None:
            continue
        sheet, bgr, imaged, n = built
        covered = mask_to_sheet(fr.coverage.mask, sheet) if fr.coverage is not None else None
        res_mm = sheet.res_m * 1e3
        scale = f"{res_mm:.1f} mm/px" + (
            f" (downsampled from {sheet.requested_res_m * 1e3:.1f})" if sheet.downsampled else ""
        )
        cov = f"{fr.coverage.covered:.0%}" if fr.coverage is not None else "n/a"
        title = f"{fr.column_name} {fr.label} face (mission C{fr.column_id:02d} f{fr.face})"
        subtitle = (
            f"{scale}; {fr.surface.height_m:.2f} m high from {fr.height_source}; "
            f"{n} images; green: {cov} at <= {run.params.target_gsd_m * 1e3:g} mm/px"
        )
        sheet_img = annotate(sheet, bgr, imaged, covered, title, subtitle)
        rel = Path("mosaics") / f"{fr.key}.jpg"
        if not write_jpeg(run.folder / rel, sheet_img, p.jpeg_quality):
            raise ValueError(f"{fr.key}: JPEG encoding of the mosaic failed")
        out[fr.key] = Mosaic(
            rel,
            sheet.res_m,
            sheet.downsampled,
            n,
            float(imaged.mean()),
            sheet.width_px,
            sheet.height_px,
        )
    return out


def write_thumbnail(src: Path, dst: Path, width_px: int = 240, quality: int = 80) -> bool:
    """A small JPEG of ``src`` (``width_px`` wide) at ``dst``; kept when newer than the source.
    False when the source cannot be read."""
    try:
        if dst.exists() and dst.stat().st_mtime >= src.stat().st_mtime:
            return True
    except OSError:
        return False
    img = cv2.imread(str(src), cv2.IMREAD_COLOR)
    if img is None:
        return False
    h, w = img.shape[:2]
    if w > width_px:
        img = cv2.resize(
            img, (width_px, max(1, round(h * width_px / w))), interpolation=cv2.INTER_AREA
        )
    return write_jpeg(dst, img, quality)


def write_jpeg(path: Path, bgr: np.ndarray, quality: int) -> bool:
    """Encode and write atomically (the folder is made); False when encoding fails."""
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        return False
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StorageError.from_os(exc, path.parent) from None
    write_bytes_atomic(path, buf.tobytes())
    return True
