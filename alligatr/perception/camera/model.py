"""The camera model: a pinhole with OpenCV's lens distortion, on a mount on the drone.

The frames a pixel goes through are :mod:`alligatr.perception.camera`'s: :class:`CameraModel`
takes pixels to normalized rays in the camera frame (:meth:`~CameraModel.undistort`) and back
(:meth:`~CameraModel.project`), and its mount and a body attitude to ENU
(:meth:`~CameraModel.camera_to_enu`). It reads and writes OpenCV's calibration files; the
presets and checkerboard calibration are their own modules beside this one.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import numpy.typing as npt

from alligatr.errors import CalibrationError
from alligatr.perception.camera.rotations import body_to_enu, rotation_zyx

if TYPE_CHECKING:
    from alligatr.mission.model import Intrinsics, Sensor

FloatArray = npt.NDArray[np.float64]
Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float],
                tuple[float, float, float]]
RPY = tuple[float, float, float]

# OpenCV's distortion vectors come in these lengths: (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2,
# s3, s4[, tau_x, tau_y]]]]).
_DISTORTION_LENGTHS = (4, 5, 8, 12, 14)
# cv2.undistortPoints runs exactly 5 fixed-point iterations by default, which leaves pixels of
# error towards a wide lens's corners; iterate to convergence instead (the eps is a reprojection
# error in pixels). 1e-10 px is far below any detector's noise and keeps round trips exact.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)


# The head of an OpenCV error: its version, the source file and line that raised it, and the
# error's number, as in "OpenCV(4.10.0) /io/opencv/.../persistence.cpp:684: error: (-212:
# Parsing error) "; what follows is what a person needs.
_OPENCV_HEAD = re.compile(r"^OpenCV\([^)]*\) \S+:\d+: error: \(-?\d+: ?([^)]*)\) ")


def _opencv_message(exc: BaseException, limit: int = 200) -> str:
    """OpenCV's own words for a failure, on one line (a SystemError wraps them as its cause).

    Without the version and OpenCV's source file in front: ``Parsing error: parseValue in
    function 'cam.yaml(1): Missing , between the elements'``.
    """
    inner = exc.__cause__ or exc.__context__ if isinstance(exc, SystemError) else None
    text = _OPENCV_HEAD.sub(r"\1: ", " ".join(str(inner or exc).split()))
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _as_matrix3(value: Any) -> Matrix3:
    m = np.asarray(value, dtype=np.float64)
    if m.shape != (3, 3):
        raise ValueError(f"camera matrix must be 3 x 3, not {m.shape}")
    rows = tuple(tuple(float(x) for x in row) for row in m)
    return (rows[0], rows[1], rows[2])  # type: ignore[return-value]


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera with OpenCV lens distortion and a mount on the drone.

    Immutable and hashable: the matrix and the coefficients are tuples (a numpy array given to
    the constructor is converted). The numpy forms are :attr:`camera_matrix` and
    :attr:`dist_coeffs` (read-only arrays).

    Attributes:
        width_px, height_px: The image's size in pixels.
        matrix: The 3 x 3 intrinsic matrix ``K`` (``fx, skew, cx; 0, fy, cy; 0, 0, 1``),
            pixels, row by row.
        distortion: OpenCV's coefficients ``(k1, k2, p1, p2, k3)`` (4, 8, 12 or 14 are
            accepted too, as OpenCV writes them); all zero for an ideal pinhole.
        name: What the camera is (a preset's name, a file's).
        mount_rad: (roll, pitch, yaw) of the camera relative to pointing straight down with
            the image's x-axis along the body's x-axis (see :mod:`alligatr.perception.camera`).
    """

    width_px: int
    height_px: int
    matrix: Matrix3
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    name: str = ""
    mount_rad: RPY = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        matrix = _as_matrix3(self.matrix)
        distortion = tuple(float(x) for x in np.asarray(self.distortion, np.float64).ravel())
        mount = tuple(float(x) for x in self.mount_rad)
        object.__setattr__(self, "matrix", matrix)
        object.__setattr__(self, "distortion", distortion)
        object.__setattr__(self, "mount_rad", mount)
        object.__setattr__(self, "width_px", int(self.width_px))
        object.__setattr__(self, "height_px", int(self.height_px))
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError(f"image size must be positive, not {self.width_px} x "
                             f"{self.height_px}")
        if len(distortion) not in _DISTORTION_LENGTHS:
            raise ValueError(f"distortion must have 4, 5, 8, 12 or 14 coefficients, not "
                             f"{len(distortion)}")
        if len(mount) != 3:
            raise ValueError(f"mount_rad must be (roll, pitch, yaw), not {len(mount)} values")
        values = (*(x for row in matrix for x in row), *distortion, *mount)
        if not all(math.isfinite(x) for x in values):
            raise ValueError("camera matrix, distortion and mount must be finite")
        if matrix[0][0] <= 0.0 or matrix[1][1] <= 0.0:
            raise ValueError(f"focal lengths must be positive, not fx={matrix[0][0]}, "
                             f"fy={matrix[1][1]}")
        if matrix[1][0] != 0.0 or matrix[2] != (0.0, 0.0, 1.0):
            raise ValueError("camera matrix must be upper triangular with K[2] = (0, 0, 1)")

    # -- constructors --------------------------------------------------------------------

    @classmethod
    def from_fov(cls, width_px: int, height_px: int, hfov_rad: float, vfov_rad: float, *,
                 name: str = "", mount_rad: RPY = (0.0, 0.0, 0.0)) -> CameraModel:
        """An ideal pinhole from its resolution and field of view (seed equations 3 and 4).

        ``fx = (w/2) / tan(hfov/2)``, ``fy = (h/2) / tan(vfov/2)``, the principal point at the
        image's centre, no distortion.

        Raises:
            ValueError: A size that is not positive or a field of view outside (0, pi).
        """
        for fov in (hfov_rad, vfov_rad):
            if not 0.0 < fov < math.pi:
                raise ValueError(f"field of view must be in (0, pi) rad, not {fov}")
        fx = (width_px / 2.0) / math.tan(hfov_rad / 2.0)
        fy = (height_px / 2.0) / math.tan(vfov_rad / 2.0)
        matrix = ((fx, 0.0, width_px / 2.0), (0.0, fy, height_px / 2.0), (0.0, 0.0, 1.0))
        return cls(width_px, height_px, matrix, name=name, mount_rad=mount_rad)

    @classmethod
    def from_sensor(cls, sensor: Sensor) -> CameraModel:
        """The camera a mission's sensor declares, on its mount.

        With a ``calibration:``, the lens is the calibration's (its intrinsics, distortion and
        image size), as ``validate`` read it into the model, or read from its file now for a
        mission loaded without reading it. Otherwise the ideal pinhole of its resolution and
        field of view.

        Raises:
            CalibrationError: A calibration file that was not read and cannot be now.
        """
        mount = (float(sensor.mount_rad[0]), float(sensor.mount_rad[1]),
                 float(sensor.mount_rad[2]))
        calibration = sensor.calibration
        if calibration is None:
            return cls.from_fov(sensor.resolution[0], sensor.resolution[1], sensor.fov_rad[0],
                                sensor.fov_rad[1], name=sensor.name, mount_rad=mount)
        lens = calibration.intrinsics
        if lens is None:
            return cls.from_calibration_file(calibration.path, name=sensor.name,
                                             mount_rad=mount)
        return cls(lens.width_px, lens.height_px, lens.matrix, lens.distortion,
                   name=sensor.name, mount_rad=mount)

    @classmethod
    def from_calibration_file(cls, path: str | os.PathLike[str], *, name: str | None = None,
                              mount_rad: RPY = (0.0, 0.0, 0.0)) -> CameraModel:
        """Read an OpenCV FileStorage calibration (YAML, XML or JSON, by the file's suffix).

        The nodes are those a ``cv2.calibrateCamera`` result is usually saved with (and that
        :meth:`save_calibration` writes): ``camera_matrix``, ``distortion_coefficients``,
        ``image_width`` and ``image_height``. A missing ``distortion_coefficients`` means none.

        Raises:
            CalibrationError: The file cannot be opened or lacks a node, or its values do not
                make a camera.
        """
        where = os.fspath(path)
        if not Path(where).is_file():
            raise CalibrationError(f"read calibration {where!r}: no such file")
        try:
            fs = cv2.FileStorage(where, cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as exc:  # the parser's error surfaces as either
            raise CalibrationError(f"read calibration {where!r}: OpenCV cannot parse it "
                                   f"({_opencv_message(exc)})") from exc
        try:
            if not fs.isOpened():
                raise CalibrationError(f"read calibration {where!r}: OpenCV cannot open it")
            missing = [key for key in ("camera_matrix", "image_width", "image_height")
                       if fs.getNode(key).empty()]
            if missing:
                raise CalibrationError(f"read calibration {where!r}: no "
                                       f"{', '.join(missing)} node")
            matrix = fs.getNode("camera_matrix").mat()
            dist_node = fs.getNode("distortion_coefficients")
            distortion = (np.zeros(5) if dist_node.empty() else dist_node.mat())
            width, height = fs.getNode("image_width").real(), fs.getNode("image_height").real()
        except (cv2.error, SystemError) as exc:  # a node of the wrong kind
            raise CalibrationError(f"read calibration {where!r}: OpenCV cannot read it "
                                   f"({_opencv_message(exc)})") from exc
        finally:
            fs.release()
        if matrix is None or distortion is None:
            raise CalibrationError(f"read calibration {where!r}: camera_matrix and "
                                   "distortion_coefficients must be matrices")
        try:
            return cls(int(width), int(height), _as_matrix3(matrix),
                       tuple(float(x) for x in np.asarray(distortion).ravel()),
                       name=Path(where).stem if name is None else name, mount_rad=mount_rad)
        except ValueError as exc:
            raise CalibrationError(f"read calibration {where!r}: {exc}") from exc

    def save_calibration(self, path: str | os.PathLike[str]) -> None:
        """Write the intrinsics as :meth:`from_calibration_file` reads them.

        The format follows the suffix (``.yaml``/``.yml``, ``.xml``, ``.json``). The mount is
        not written: it belongs to the mission's sensor, not to the lens.

        Raises:
            CalibrationError: OpenCV cannot open the file for writing.
        """
        where = os.fspath(path)
        try:
            fs = cv2.FileStorage(where, cv2.FILE_STORAGE_WRITE)
        except (cv2.error, SystemError) as exc:
            raise CalibrationError(f"write calibration {where!r}: OpenCV refused "
                                   f"({_opencv_message(exc)})") from exc
        try:
            if not fs.isOpened():
                raise CalibrationError(f"write calibration {where!r}: OpenCV cannot open it")
            fs.write("image_width", self.width_px)
            fs.write("image_height", self.height_px)
            fs.write("camera_matrix", np.array(self.matrix, dtype=np.float64))
            fs.write("distortion_coefficients",
                     np.array(self.distortion, dtype=np.float64).reshape(1, -1))
        finally:
            fs.release()

    def scaled(self, width_px: int, height_px: int, *, name: str | None = None) -> CameraModel:
        """The same lens read out at another resolution (a binned or cropped-free mode).

        Focal lengths and the principal point scale with the image (pixel coordinates counted
        from the top-left corner, as everywhere here); distortion coefficients act on
        normalized coordinates and do not change.

        Raises:
            ValueError: A size that is not positive.
        """
        if width_px <= 0 or height_px <= 0:
            raise ValueError(f"image size must be positive, not {width_px} x {height_px}")
        sx, sy = width_px / self.width_px, height_px / self.height_px
        (fx, skew, cx), (_, fy, cy), _ = self.matrix
        matrix = ((fx * sx, skew * sx, cx * sx), (0.0, fy * sy, cy * sy), (0.0, 0.0, 1.0))
        return CameraModel(width_px, height_px, matrix, self.distortion,
                           name=self.name if name is None else name, mount_rad=self.mount_rad)

    def with_mount(self, mount_rad: RPY) -> CameraModel:
        """The same camera on another mount (roll, pitch, yaw, radians)."""
        return CameraModel(self.width_px, self.height_px, self.matrix, self.distortion,
                           name=self.name, mount_rad=mount_rad)

    # -- derived -------------------------------------------------------------------------

    @property
    def fx(self) -> float:
        """Focal length along ``u``, pixels."""
        return self.matrix[0][0]

    @property
    def fy(self) -> float:
        """Focal length along ``v``, pixels."""
        return self.matrix[1][1]

    @property
    def principal_point(self) -> tuple[float, float]:
        """``(cx, cy)``, pixels."""
        return (self.matrix[0][2], self.matrix[1][2])

    @cached_property
    def camera_matrix(self) -> FloatArray:
        """``K`` as a read-only 3 x 3 float64 array."""
        m = np.array(self.matrix, dtype=np.float64)
        m.flags.writeable = False
        return m

    @cached_property
    def dist_coeffs(self) -> FloatArray:
        """The distortion coefficients as a read-only float64 array."""
        d = np.array(self.distortion, dtype=np.float64)
        d.flags.writeable = False
        return d

    @cached_property
    def is_distorted(self) -> bool:
        """True if any distortion coefficient is non-zero."""
        return any(x != 0.0 for x in self.distortion)

    @cached_property
    def _principal_and_focal(self) -> tuple[FloatArray, FloatArray]:
        """``(cx, cy)`` and ``(fx, fy)``, read-only, for :meth:`normalize`."""
        (fx, _, cx), (_, fy, cy), _ = self.matrix
        principal, focal = np.array([cx, cy]), np.array([fx, fy])
        principal.flags.writeable = focal.flags.writeable = False
        return principal, focal

    @cached_property
    def mount_rotation(self) -> FloatArray:
        """The rotation from the camera frame to the body's FRD frame (read-only 3 x 3)."""
        r = rotation_zyx(*self.mount_rad)
        r.flags.writeable = False
        return r

    def camera_to_enu(self, roll_rad: Any, pitch_rad: Any, yaw_rad: Any) -> FloatArray:
        """The rotation from this camera's frame to ENU for a body attitude, broadcast.

        ``body_to_enu(roll, pitch, yaw) @ mount_rotation``; see :mod:`alligatr.perception.camera`.
        (Without a mount, ``body_to_enu``'s: multiplying by the identity would change nothing.)
        """
        out: FloatArray = body_to_enu(roll_rad, pitch_rad, yaw_rad)
        if self.mount_rad != (0.0, 0.0, 0.0):
            out = out @ self.mount_rotation
        return out

    @property
    def fov_rad(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view of the ideal pinhole, through the centre."""
        (fx, _, cx), (_, fy, cy), _ = self.matrix
        return (math.atan(cx / fx) + math.atan((self.width_px - cx) / fx),
                math.atan(cy / fy) + math.atan((self.height_px - cy) / fy))

    @property
    def equivalent_fov_rad(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view of the ideal centred pinhole with this footprint.

        ``2 atan(footprint / 2)`` per metre of height (:meth:`footprint_m`): the rays of the
        image's edges through the principal point, its distortion undone. What a mission's
        ``fov`` should be for this lens, since the motion primitives plan with the footprint
        ``2 h tan(fov / 2)``; :attr:`fov_rad` for a lens without distortion whose principal
        point is the image's centre. NaN where an edge does not undistort.
        """
        along_x, along_y = self.footprint_m(1.0)
        return (2.0 * math.atan(along_x / 2.0), 2.0 * math.atan(along_y / 2.0))

    @property
    def intrinsics(self) -> Intrinsics:
        """The lens as a mission's model keeps it (:class:`~alligatr.mission.model.Intrinsics`)."""
        from alligatr.mission.model import Intrinsics

        return Intrinsics(self.width_px, self.height_px, self.matrix, self.distortion,
                          self.equivalent_fov_rad)

    def footprint_m(self, altitude_m: float) -> tuple[float, float]:
        """Ground covered (along image x, along image y), metres, looking straight down.

        Measured through the principal point between the image's edges, after undistortion,
        from ``altitude_m`` over flat ground with the camera level (attitude and mount not
        applied), as :meth:`alligatr.mission.model.Sensor.footprint_m` does for an ideal lens.
        """
        cx, cy = self.principal_point
        edges = np.array([[0.0, cy], [float(self.width_px), cy], [cx, 0.0],
                          [cx, float(self.height_px)]])
        n = self.undistort(edges)
        return (altitude_m * float(n[1, 0] - n[0, 0]), altitude_m * float(n[3, 1] - n[2, 1]))

    # -- points ----------------------------------------------------------------------------

    def normalize(self, pixels_px: npt.ArrayLike, axis: int = -1) -> FloatArray:
        """``K^-1 (u, v, 1)`` of pixels, elementwise, leaving the lens's distortion out.

        What :meth:`undistort` gives for an ideal pinhole, ``y = (v - cy) / fy`` and
        ``x = (u - cx - skew y) / fx``, for pixels of any shape whose ``axis`` holds ``(u,
        v)`` (``... x 2`` by default; ``2 x ...`` with ``axis=0``), without its NaN for rows
        that are not finite (inf in gives inf or NaN out; call under ``np.errstate`` to keep
        that quiet).
        """
        pts = np.asarray(pixels_px, dtype=np.float64)
        principal, focal = self._principal_and_focal
        axis %= pts.ndim
        if axis != pts.ndim - 1:
            shape = (2, *(1,) * (pts.ndim - 1 - axis))
            principal, focal = principal.reshape(shape), focal.reshape(shape)
        out: FloatArray = pts - principal
        out /= focal
        skew = self.matrix[0][1]
        if skew != 0.0:
            first, second = ((slice(None),) * axis + (k,) for k in (0, 1))
            out[first] = (pts[first] - self.matrix[0][2] - skew * out[second]) / self.matrix[0][0]
        return out

    def undistort(self, pixels_px: npt.ArrayLike) -> FloatArray:
        """Normalized image coordinates ``(x/z, y/z)`` of pixels, vectorized.

        Args:
            pixels_px: ``N x 2`` pixel coordinates ``(u, v)``.

        Returns:
            ``N x 2`` float64. Exact for an ideal pinhole (:meth:`normalize`); with distortion,
            OpenCV's iterative ``cv2.undistortPoints`` run to convergence. Rows that are not
            finite in, or whose iteration does not converge to a finite value, are NaN out.
        """
        pts = np.asarray(pixels_px, dtype=np.float64).reshape(-1, 2)
        if not self.is_distorted:
            with np.errstate(over="ignore", invalid="ignore"):  # inf in, NaN out, no warning
                out = self.normalize(pts)
        else:
            out = np.full(pts.shape, np.nan)
            finite = np.isfinite(pts).all(axis=1)
            if finite.any():
                und = cv2.undistortPoints(np.ascontiguousarray(pts[finite]).reshape(-1, 1, 2),
                                          self.camera_matrix, self.dist_coeffs,
                                          criteria=_UNDISTORT_CRITERIA)
                out[finite] = und.reshape(-1, 2)
        bad = ~np.isfinite(out).all(axis=1)
        if bad.any():
            out[bad] = np.nan
        return out

    def undistortion_jacobian(self, normalized: npt.ArrayLike) -> FloatArray:
        """The derivatives of :meth:`undistort` in the pixel, at the points it gave.

        ``d (x, y) / d (u, v)`` is the inverse of the lens model's ``d (u, v) / d (x, y)`` at
        ``(x, y)``, which OpenCV's ``cv2.projectPoints`` computes analytically: so this is
        exact where the undistortion converged (to rounding; a difference quotient of
        :meth:`undistort` is as good as its convergence, about 1e-9 relative).

        Args:
            normalized: ``N x 2`` normalized image coordinates, as :meth:`undistort` gives them.

        Returns:
            ``N x 2 x 2``: per point, ``[[dx/du, dx/dv], [dy/du, dy/dv]]``; ``K^-1``'s for an
            ideal pinhole. NaN for rows that are not finite, or where the lens model's
            Jacobian is not invertible.
        """
        n = np.asarray(normalized, dtype=np.float64).reshape(-1, 2)
        (fx, skew, _), (_, fy, _), _ = self.matrix
        out: FloatArray = np.full((n.shape[0], 2, 2), np.nan)
        finite = np.isfinite(n).all(axis=1)
        if not self.is_distorted:
            out[finite] = ((1.0 / fx, -skew / (fx * fy)), (0.0, 1.0 / fy))
            return out
        if finite.any():
            points = np.ones((int(np.count_nonzero(finite)), 3))
            points[:, :2] = n[finite]
            _, jac = cv2.projectPoints(points, np.zeros(3), np.zeros(3), self.camera_matrix,
                                       self.dist_coeffs)
            # Rows alternate u and v; columns 3 to 5 are d/d(translation), here d/d(point),
            # whose z is fixed at 1.
            du, dv = jac[0::2, 3:5], jac[1::2, 3:5]
            inverse = np.empty((points.shape[0], 2, 2))
            inverse[:, 0, 0], inverse[:, 0, 1] = dv[:, 1], -du[:, 1]
            inverse[:, 1, 0], inverse[:, 1, 1] = -dv[:, 0], du[:, 0]
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                inverse /= (du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0])[:, None, None]
            out[finite] = inverse
        bad = ~np.isfinite(out).all(axis=(1, 2))
        if bad.any():
            out[bad] = np.nan
        return out

    def project(self, points_cam: npt.ArrayLike) -> FloatArray:
        """Pixels of points in the camera frame, with distortion, vectorized.

        Args:
            points_cam: ``N x 3`` points in the camera frame (metres or any unit).

        Returns:
            ``N x 2`` pixel coordinates; NaN for points not in front of the lens (``z <= 0``)
            or not finite. With distortion, ``cv2.projectPoints``.
        """
        pts = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        out: FloatArray = np.full((pts.shape[0], 2), np.nan)
        ok = np.isfinite(pts).all(axis=1) & (pts[:, 2] > 0.0)
        if not ok.any():
            return out
        front = pts[ok]
        if self.is_distorted:
            px, _ = cv2.projectPoints(np.ascontiguousarray(front), np.zeros(3), np.zeros(3),
                                      self.camera_matrix, self.dist_coeffs)
            out[ok] = px.reshape(-1, 2)
        else:
            (fx, skew, cx), (_, fy, cy), _ = self.matrix
            with np.errstate(over="ignore", invalid="ignore"):  # a point at z = 1e-300
                x, y = front[:, 0] / front[:, 2], front[:, 1] / front[:, 2]
                out[ok] = np.stack([fx * x + skew * y + cx, fy * y + cy], axis=1)
        out[~np.isfinite(out).all(axis=1)] = np.nan
        return out


def read_intrinsics(path: str | os.PathLike[str]) -> Intrinsics:
    """A calibration file's lens, as a mission's model keeps it.

    ``validate``'s calibration reader (:data:`alligatr.mission.builder.CalibrationReader`).

    Raises:
        CalibrationError: As :meth:`CameraModel.from_calibration_file` does.
    """
    return CameraModel.from_calibration_file(path).intrinsics


__all__ = ["CameraModel", "read_intrinsics"]
