"""Calibrating a camera from views of a checkerboard, with OpenCV.

The result is a :class:`~alligatr.perception.camera.model.CameraModel`; it is saved and read
back with its :meth:`~alligatr.perception.camera.model.CameraModel.save_calibration` and
:meth:`~alligatr.perception.camera.model.CameraModel.from_calibration_file`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from alligatr.errors import CalibrationError
from alligatr.perception.camera.model import CameraModel, _as_matrix3

ImageSource = str | os.PathLike[str] | npt.NDArray[np.uint8]


def _grey(source: ImageSource) -> npt.NDArray[np.uint8] | None:
    """The image as 8-bit grey, or None if it cannot be read as one."""
    image: Any = (source if isinstance(source, np.ndarray)
                  else cv2.imread(os.fspath(source), cv2.IMREAD_UNCHANGED))
    if image is None or image.dtype != np.uint8 or image.ndim not in (2, 3):
        return None
    if image.ndim == 3:
        if image.shape[2] not in (3, 4):
            return None
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3
                             else cv2.COLOR_BGRA2GRAY)
    grey: npt.NDArray[np.uint8] = np.ascontiguousarray(image)
    return grey


def calibrate(images: Iterable[ImageSource], board: tuple[int, int], square_m: float, *,
              name: str = "calibrated", min_views: int = 3) -> CameraModel:
    """Calibrate a camera from views of a checkerboard (OpenCV's method).

    Each view's inner corners are found with ``cv2.findChessboardCorners``, refined with
    ``cv2.cornerSubPix``, and all views go to ``cv2.calibrateCamera`` (the standard
    ``k1, k2, p1, p2, k3`` model). Save the result with :meth:`CameraModel.save_calibration`.

    Args:
        images: Image files (anything ``cv2.imread`` reads), or uint8 arrays (grey or BGR),
            all of one size.
        board: Inner corners per row and per column, ``(cols, rows)``, as OpenCV counts them
            (a board of 10 x 7 squares has 9 x 6 inner corners).
        square_m: A square's side, metres (scales the extrinsics only; intrinsics do not
            depend on it).
        name: The resulting camera's name.
        min_views: The fewest views with the board found that the calibration accepts.

    Raises:
        CalibrationError: Images of different sizes, unreadable ones, or fewer than
            ``min_views`` views in which the board was found.
    """
    cols, rows = board
    if cols < 2 or rows < 2 or not square_m > 0.0:
        raise CalibrationError(f"calibrate: board {board} with {square_m} m squares cannot be "
                               "used; it needs at least 2 x 2 inner corners and a positive size")
    grid = np.zeros((cols * rows, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    object_points: list[npt.NDArray[np.float32]] = []
    image_points: list[npt.NDArray[np.float32]] = []
    size: tuple[int, int] | None = None
    seen = 0
    for index, source in enumerate(images):
        seen += 1
        grey = _grey(source)
        label = source if not isinstance(source, np.ndarray) else f"image {index}"
        if grey is None:
            raise CalibrationError(f"calibrate: cannot read {label!s} as an 8-bit image")
        this_size = (grey.shape[1], grey.shape[0])
        if size is None:
            size = this_size
        elif this_size != size:
            raise CalibrationError(f"calibrate: {label!s} is {this_size[0]} x {this_size[1]}, "
                                   f"the first image {size[0]} x {size[1]}")
        found, corners = cv2.findChessboardCorners(
            grey, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not found:
            continue
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)
        object_points.append(grid)
        image_points.append(corners.astype(np.float32))
    if size is None or len(image_points) < min_views:
        raise CalibrationError(f"calibrate: the {cols} x {rows} board was found in "
                               f"{len(image_points)} of {seen} images; at least {min_views} "
                               "are needed")
    _, matrix, distortion, _, _ = cv2.calibrateCamera(object_points, image_points, size,
                                                      None, None)
    return CameraModel(size[0], size[1], _as_matrix3(matrix),
                       tuple(float(x) for x in np.asarray(distortion).ravel()[:5]), name=name)


__all__ = ["calibrate"]
