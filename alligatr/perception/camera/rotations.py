"""Rotations between the body, camera and field frames, broadcast over arrays.

The frames and the aerospace sequence are :mod:`alligatr.perception.camera`'s:
``R_enu_body = T @ Rz(pi/2 - yaw) @ Ry(pitch) @ Rx(roll)``, ``T`` swapping north and east and
flipping down to up. Entry by entry the same products and sums in every form (a whole array of
matrices, or column by column for vectorized code), so every form gives the same numbers to the
bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def _trig(angles: FloatArray, shape: tuple[int, ...]) -> FloatArray:
    """``4 x 3 x shape``: the sines, cosines, minus the sines and minus the cosines of angles.

    ``angles`` is ``3 x ...`` (roll, pitch, heading), broadcasting to ``shape``. So laid out,
    the negated factors that :func:`_rotation_columns` multiplies by are one slice.
    """
    trig = np.empty((4, 3, *shape))
    np.sin(angles, out=trig[0])
    np.cos(angles, out=trig[1])
    np.negative(trig[:2], out=trig[2:])
    return trig


def _rotation_columns(trig: FloatArray, out: FloatArray, enu: bool) -> None:
    """``Rz(heading) @ Ry(pitch) @ Rx(roll)`` from :func:`_trig`, column by column.

    ``out[j, i]`` (``3 x 3 x ...``, perhaps a view) gets the entry ``R[i, j]``: entry by entry
    the products and sums of :func:`rotation_zyx`'s formulas, in the same order (so the same
    to the bit: a product by a negated factor is the negated product, exactly), two rows per
    array operation. ``enu``: the entries of ``T @ R`` instead (:mod:`alligatr.perception.camera`'s
    NED-to-ENU ``T``: the first two rows swapped and the third negated).
    """
    cp, sr, cr = trig[1, 1], trig[0, 0], trig[1, 0]
    # q: the heading's pair in the first two rows' pitch terms; b: in their roll terms.
    if enu:  # q = (sin h, cos h), b = (cos h, -sin h); the third row (sp, -cp sr, -cp cr)
        q, b, corner, third = trig[0:2, 2], trig[1:3, 2], trig[0, 1], trig[2:, 0]
    else:    # q = (cos h, sin h), b = (-sin h, cos h); the third row (-sp, cp sr, cp cr)
        q, b, corner, third = trig[1::-1, 2], trig[2:0:-1, 2], trig[2, 1], trig[:2, 0]
    np.multiply(q, cp, out=out[0, :2])
    out[0, 2] = corner
    qs = q * trig[0, 1]
    # Columns 1 and 2 of the first two rows: (q sp) sr + b cr and (q sp) cr - b sr.
    np.multiply(qs, sr, out=out[1, :2])
    out[1, :2] += b * cr
    np.multiply(qs, cr, out=out[2, :2])
    out[2, :2] += b * trig[2, 0]
    np.multiply(third, cp, out=out[1:, 2])


def _rotation(roll_rad: Any, pitch_rad: Any, yaw_rad: Any, enu: bool) -> FloatArray:
    """:func:`rotation_zyx` (``enu``: :func:`body_to_enu`), ``broadcast x 3 x 3``."""
    r, p, y = (np.asarray(roll_rad, dtype=np.float64), np.asarray(pitch_rad, dtype=np.float64),
               np.asarray(yaw_rad, dtype=np.float64))
    shape = np.broadcast_shapes(r.shape, p.shape, y.shape)
    angles = np.empty((3, *shape))
    angles[0], angles[1], angles[2] = r, p, np.pi / 2.0 - y if enu else y
    out: FloatArray = np.empty((*shape, 3, 3))
    nd = len(shape)
    _rotation_columns(_trig(angles, shape), out.transpose(nd + 1, nd, *range(nd)), enu)
    return out


def rotation_zyx(roll_rad: Any, pitch_rad: Any, yaw_rad: Any) -> FloatArray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)``: the aerospace sequence, broadcast over arrays.

    Each argument is a float or an array; the result has shape ``broadcast + (3, 3)``. The
    rotation takes vectors from the rotated frame to the reference frame::

        [[cy cp, cy sp sr - sy cr, cy sp cr + sy sr],
         [sy cp, sy sp sr + cy cr, sy sp cr - cy sr],
         [-sp,   cp sr,            cp cr           ]]
    """
    return _rotation(roll_rad, pitch_rad, yaw_rad, enu=False)


def body_to_enu(roll_rad: Any, pitch_rad: Any, yaw_rad: Any) -> FloatArray:
    """The rotation from the body's FRD frame to the field's ENU frame, broadcast over arrays.

    Args:
        roll_rad: Aerospace roll (positive: right wing down).
        pitch_rad: Aerospace pitch (positive: nose up).
        yaw_rad: Heading of body x from east, counter-clockwise (ENU yaw).

    Returns:
        ``R`` with ``v_enu = R @ v_body``; shape ``broadcast + (3, 3)``: ``T @ rotation_zyx(roll,
        pitch, pi/2 - yaw)`` with ``T`` :mod:`alligatr.perception.camera`'s, whose rows it
        permutes and negates (exactly).
    """
    return _rotation(roll_rad, pitch_rad, yaw_rad, enu=True)


def body_to_enu_columns(angles_rad: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:func:`body_to_enu` column by column, and what it is built from; for vectorized code.

    Args:
        angles_rad: ``3 x ...``: roll, pitch and yaw.

    Returns:
        ``3 x 3 x ...``, C-contiguous, whose ``[j, i]`` is the array of the entries ``R[i,
        j]`` (the same numbers as :func:`body_to_enu`'s); and ``4 x 3 x ...``: the sines, the
        cosines, minus the sines and minus the cosines of roll, pitch and the NED heading
        ``pi/2 - yaw``.
    """
    shape = angles_rad.shape[1:]
    angles = np.empty((3, *shape))
    angles[:2] = angles_rad[:2]
    np.subtract(np.pi / 2.0, angles_rad[2], out=angles[2, ...])
    trig = _trig(angles, shape)
    out: FloatArray = np.empty((3, 3, *shape))
    _rotation_columns(trig, out, enu=True)
    return out, trig


__all__ = ["body_to_enu", "body_to_enu_columns", "rotation_zyx"]
