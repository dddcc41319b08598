"""How much of a column face a set of images covers, and at what resolution.

A face is a vertical rectangle: from the floor (z = 0) to the underside of whatever sits on the
column (cap beam or deck), as wide as the column side. It is sampled on a grid of small cells; a
cell counts as imaged by a capture when it projects inside the image, lies in front of the camera,
is seen from its outward side at a view angle within the limit, and its ground sampling distance
(GSD, the length one pixel covers on the surface) is at or below the target. Coverage is the
imaged share of the face area.

GSD is the longest side of one pixel's footprint on the face: the inverse of the smallest
singular value of the 2x2 Jacobian d(u, v)/d(s, z) of the pinhole projection restricted to the
face plane (s along the face, z up). Straight on at range ``d`` it is ``d / f``; a face seen at
view angle ``theta`` stretches it by about ``1 / cos(theta)``. Occlusion by other bodies is not
modelled: faces are judged against their own column only, which a front-side test covers (a
column never hides its own face from a camera in front of it).

Pure numpy: frames are 4x4 arrays (camera optical frame: x right, y down, z forward), units
metres and radians; the same functions serve the mission (map frame, estimated faces) and the
evaluation (world frame, true faces).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from core.camera import CameraIntrinsics


@dataclass(frozen=True)
class CoverageParams:
    """What counts as an inspection-grade view of a cell of a face."""

    target_gsd_m: float = 0.002
    """Coarsest ground sampling distance that counts (2 mm per pixel: 0.2-0.3 mm cracks are
    then a tenth of a pixel wide, which contrast still shows; inspection practice)."""
    fine_gsd_m: float = 0.001
    """The finer resolution asked of the bottom ``fine_height_m`` of each face."""
    fine_height_m: float = 1.0
    """Height from the floor of the band that must reach ``fine_gsd_m`` (splash zone, impact)."""
    max_view_angle_rad: float = math.radians(60.0)
    """Steepest angle between the line of sight and the face normal that counts."""
    cell_m: float = 0.05
    """Side of the square cells the face is sampled on."""
    margin_px: float = 2.0
    """Cells this close to the image border do not count (lens fall-off, edge blur)."""


@dataclass(frozen=True)
class FaceSurface:
    """One vertical face: ``center_xy`` on the floor, outward ``normal_xy`` (unit), ``width_m``
    along the face, from ``z0_m`` to ``z1_m`` above the floor."""

    column: int | str
    face: int
    center_xy: tuple[float, float]
    normal_xy: tuple[float, float]
    width_m: float
    z0_m: float
    z1_m: float

    @property
    def height_m(self) -> float:
        return self.z1_m - self.z0_m

    @property
    def area_m2(self) -> float:
        return self.width_m * self.height_m

    def along_xy(self) -> np.ndarray:
        """Unit vector along the face, to the left when looking at it from outside."""
        nx, ny = self.normal_xy
        return np.array([ny, -nx])

    def cells(self, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres ``(N, 3)`` and their (s, z) face coordinates ``(N, 2)``: s along the
        face from its centre, z above the floor."""
        nu = max(1, int(math.ceil(self.width_m / cell_m)))
        nz = max(1, int(math.ceil(self.height_m / cell_m)))
        s = (np.arange(nu) + 0.5) / nu * self.width_m - self.width_m / 2
        z = self.z0_m + (np.arange(nz) + 0.5) / nz * self.height_m
        grid_s, grid_z = np.meshgrid(s, z)
        ss, zz = grid_s.ravel(), grid_z.ravel()
        a = self.along_xy()
        cx, cy = self.center_xy
        xyz = np.stack([cx + ss * a[0], cy + ss * a[1], zz], axis=1)
        return xyz, np.stack([ss, zz], axis=1)


@dataclass(frozen=True)
class CaptureView:
    """One image as the coverage model needs it: its camera pose and intrinsics, and whether the
    capture's own checks found it sharp."""

    T_cam: np.ndarray
    """4x4 camera optical frame in the frame the faces are in (world or map)."""
    intrinsics: CameraIntrinsics
    sharp: bool = True


@dataclass(frozen=True)
class FaceCoverage:
    """Coverage of one face by a set of views."""

    column: int | str
    face: int
    area_m2: float
    height_m: float
    covered: float
    """Share of the face area imaged at ``target_gsd_m`` or finer within the view-angle limit."""
    covered_any: float
    """Share in frame and in front at any resolution and angle (what the images show at all)."""
    fine_covered: float
    """Share of the bottom ``fine_height_m`` imaged at ``fine_gsd_m`` or finer."""
    covered_top_m: float
    """Highest point of the face imaged at the target GSD (0 when none)."""
    gsd_min_m: float
    """Finest GSD over the face (nan when not imaged)."""
    gsd_median_m: float
    """Median over imaged cells of the best GSD each got (nan when not imaged)."""
    n_views: int
    mask: np.ndarray = field(repr=False, compare=False)
    """(nz, nu) bool: cells imaged at the target GSD, row 0 at the floor."""

    def as_dict(self) -> dict[str, float | int | str]:
        def r(v: float, k: int = 4) -> float:
            return round(float(v), k) if np.isfinite(v) else float("nan")

        return {
            "column": self.column,
            "face": int(self.face),
            "area_m2": r(self.area_m2, 3),
            "height_m": r(self.height_m, 3),
            "covered": r(self.covered),
            "covered_any": r(self.covered_any),
            "fine_covered": r(self.fine_covered),
            "covered_top_m": r(self.covered_top_m, 3),
            "gsd_min_mm": r(self.gsd_min_m * 1e3, 3),
            "gsd_median_mm": r(self.gsd_median_m * 1e3, 3),
            "n_views": int(self.n_views),
        }


def view_gsd(
    xyz: np.ndarray,
    normal_xy: Sequence[float],
    T_cam: np.ndarray,
    K: CameraIntrinsics,
    margin_px: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point of a vertical face ``xyz (N, 3)``: ``(visible (N,) bool, gsd_m (N,),
    view_angle_rad (N,))``. ``visible``: in front of the camera, on the face's outward side,
    inside the image less ``margin_px``. GSD is ``inf`` where not visible."""
    T = np.asarray(T_cam, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    xyz = np.asarray(xyz, dtype=float)
    p_cam = (xyz - t) @ R  # = R^T (p - t), rows are points in the camera frame
    x, y, z = p_cam[:, 0], p_cam[:, 1], p_cam[:, 2]
    n = np.array([normal_xy[0], normal_xy[1], 0.0])
    to_cam = t[None, :] - xyz
    d = np.linalg.norm(to_cam, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_theta = (to_cam @ n) / d
        zs = np.where(z > 1e-6, z, np.nan)
        u = K.fx * x / zs + K.cx
        v = K.fy * y / zs + K.cy
        # Jacobian of (u, v) with respect to the face coordinates (s along, z up)
        along = np.array([n[1], -n[0], 0.0]) @ R  # face axes in the camera frame
        up = np.array([0.0, 0.0, 1.0]) @ R
        cols = []
        for e in (along, up):
            du = K.fx * (e[0] - x / zs * e[2]) / zs
            dv = K.fy * (e[1] - y / zs * e[2]) / zs
            cols.append((du, dv))
        (a, c), (b, dd) = cols  # J = [[a, b], [c, dd]]
        p = a * a + c * c
        q = a * b + c * dd
        r = b * b + dd * dd
        tr, det = p + r, p * r - q * q
        lam_min = 0.5 * (tr - np.sqrt(np.maximum(tr * tr - 4.0 * det, 0.0)))
        gsd = 1.0 / np.sqrt(lam_min)
    inside = (
        (u >= -0.5 + margin_px)
        & (u <= K.width - 0.5 - margin_px)
        & (v >= -0.5 + margin_px)
        & (v <= K.height - 0.5 - margin_px)
    )
    visible = (z > 1e-6) & (cos_theta > 1e-6) & inside & np.isfinite(gsd)
    gsd = np.where(visible, gsd, np.inf)
    angle = np.where(visible, np.arccos(np.clip(cos_theta, -1.0, 1.0)), np.pi / 2)
    return visible, gsd, angle


def face_coverage(
    face: FaceSurface, views: Iterable[CaptureView], params: CoverageParams | None = None
) -> FaceCoverage:
    """Coverage of ``face`` by ``views`` (unsharp views are ignored)."""
    p = params or CoverageParams()
    xyz, sz = face.cells(p.cell_m)
    n = len(xyz)
    best = np.full(n, np.inf)  # best GSD among views within the angle limit
    seen = np.zeros(n, dtype=bool)
    n_views = 0
    for view in views:
        if not view.sharp:
            continue
        visible, gsd, angle = view_gsd(
            xyz, face.normal_xy, view.T_cam, view.intrinsics, p.margin_px
        )
        if not visible.any():
            continue
        n_views += 1
        seen |= visible
        ok = visible & (angle <= p.max_view_angle_rad)
        best = np.where(ok, np.minimum(best, gsd), best)
    good = best <= p.target_gsd_m
    fine_band = sz[:, 1] <= face.z0_m + p.fine_height_m
    fine = best <= p.fine_gsd_m
    nu = max(1, int(math.ceil(face.width_m / p.cell_m)))
    imaged = np.isfinite(best)
    return FaceCoverage(
        column=face.column,
        face=face.face,
        area_m2=face.area_m2,
        height_m=face.height_m,
        covered=float(good.mean()) if n else 0.0,
        covered_any=float(seen.mean()) if n else 0.0,
        fine_covered=float(fine[fine_band].mean()) if fine_band.any() else 0.0,
        covered_top_m=float(sz[good, 1].max() + p.cell_m / 2) if good.any() else 0.0,
        gsd_min_m=float(best[imaged].min()) if imaged.any() else math.nan,
        gsd_median_m=float(np.median(best[imaged])) if imaged.any() else math.nan,
        n_views=n_views,
        mask=good.reshape(-1, nu),
    )


def box_faces(
    column: int | str,
    center_xy: Sequence[float],
    size_xy: Sequence[float],
    yaw_rad: float,
    height_m: float,
) -> list[FaceSurface]:
    """The four side faces of an upright box (faces 0: +x, 1: +y, 2: -x, 3: -y of its own axes),
    from the floor to ``height_m``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    ax, ay = np.array([c, s]), np.array([-s, c])
    center = np.asarray(center_xy, dtype=float)
    half = (float(size_xy[0]) / 2, float(size_xy[1]) / 2)
    faces = []
    for face, n in enumerate((ax, ay, -ax, -ay)):
        mid = center + n * half[face % 2]
        width = 2 * half[(face + 1) % 2]
        faces.append(
            FaceSurface(
                column=column,
                face=face,
                center_xy=(float(mid[0]), float(mid[1])),
                normal_xy=(float(n[0]), float(n[1])),
                width_m=width,
                z0_m=0.0,
                z1_m=float(height_m),
            )
        )
    return faces


def camera_pose_on_floor(
    x: float, y: float, yaw: float, T_base_cam: np.ndarray, tilt_rad: float = 0.0
) -> np.ndarray:
    """4x4 camera optical frame of a robot standing at (x, y, yaw) on the floor, its camera
    mounted at ``T_base_cam`` and tilted up by ``tilt_rad`` about the camera's own x axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    T_wb = np.eye(4)
    T_wb[:2, :2] = [[c, -s], [s, c]]
    T_wb[0, 3], T_wb[1, 3] = x, y
    T = T_wb @ np.asarray(T_base_cam, dtype=float)
    if tilt_rad:
        ct, st = math.cos(tilt_rad), math.sin(tilt_rad)
        # tilting up turns the optical axis (z) towards -y (up in the image)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])
        T = T.copy()
        T[:3, :3] = T[:3, :3] @ Rx
    return T


def summarise(coverages: Sequence[FaceCoverage]) -> dict[str, float | int]:
    """Totals over faces: area-weighted coverage, the worst face, faces at >= 95 %."""
    if not coverages:
        return {"faces": 0}
    area = np.array([c.area_m2 for c in coverages])
    cov = np.array([c.covered for c in coverages])
    fine = np.array([c.fine_covered for c in coverages])
    return {
        "faces": len(coverages),
        "covered_area_share": round(float((area * cov).sum() / max(area.sum(), 1e-12)), 4),
        "covered_mean": round(float(cov.mean()), 4),
        "covered_min": round(float(cov.min()), 4),
        "fine_covered_mean": round(float(fine.mean()), 4),
        "faces_at_95": int((cov >= 0.95).sum()),
        "faces_fine_at_95": int((fine >= 0.95).sum()),
    }
