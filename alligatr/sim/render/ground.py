"""The ground raster: grass-like noise, dirt paths and the clutter drawn in, made once a scene."""

from __future__ import annotations

import math

import cv2
import numpy as np

from alligatr.sim.render.rasters import F32, F64, U8, Mip, to_u8
from alligatr.sim.scene import Clutter, Scene


def _value_noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: float) -> F32:
    """Smooth noise of about unit variance with features about ``cell_px`` pixels across."""
    h, w = shape
    gh, gw = max(2, round(h / cell_px) + 1), max(2, round(w / cell_px) + 1)
    small = rng.standard_normal((gh, gw), dtype=np.float32)
    # Cubic interpolation of white noise keeps about 60% of its variance.
    big = cv2.resize(small * np.float32(1.3), (w, h), interpolation=cv2.INTER_CUBIC)
    result: F32 = np.asarray(big, dtype=np.float32)
    return result


def _world_polygon(item: Clutter) -> F64:
    """The outline of a clutter item in world metres."""
    f = np.array([math.cos(item.heading_rad), math.sin(item.heading_rad)])
    side = np.array([-f[1], f[0]])
    if item.shape == "rectangle":
        a = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=np.float64)
    else:
        t = np.linspace(0, 2 * math.pi, 96, endpoint=False)
        a = np.stack([np.cos(t), np.sin(t)], axis=1)
    local = a * [item.length_m / 2, item.width_m / 2]
    result: F64 = np.array([item.x_m, item.y_m]) + local[:, :1] * f + local[:, 1:] * side
    return result


def build_ground(scene: Scene) -> Mip:
    """The ground raster of ``scene`` (north up) with its clutter drawn in."""
    res = scene.ground_res_m
    margin = scene.margin_m
    w = math.ceil((scene.size_m[0] + 2 * margin) / res)
    h = math.ceil((scene.size_m[1] + 2 * margin) / res)
    x_min, y_max = -margin, -margin + h * res
    # Level-0 pixel (c, r) has its centre at (x_min + (c + 0.5) res, y_max - (r + 0.5) res).
    world_from_px = np.array([[res, 0, x_min + res / 2], [0, -res, y_max - res / 2],
                              [0, 0, 1]])
    rng = np.random.default_rng([scene.texture_seed, 0x6A11])

    # Colour varies slowly (metres): it is computed on a grid 4 times coarser and upsampled.
    coarse = 4
    ch, cw = -(-h // coarse), -(-w // coarse)
    per_m = 1.0 / (res * coarse)  # coarse pixels per metre
    # Grass: lush and pale greens mixed at the scale of metres; brown where it is dry.
    mix = np.clip(0.5 + 0.25 * (0.7 * _value_noise(rng, (ch, cw), 8.0 * per_m)
                                + 0.5 * _value_noise(rng, (ch, cw), 2.0 * per_m)), 0, 1)
    dry = np.clip(0.8 * _value_noise(rng, (ch, cw), 3.0 * per_m) - 1.0, 0, 1)
    # Dirt paths: a few meandering tracks from edge to edge, with ragged edges.
    mask = np.zeros((ch, cw), dtype=np.uint8)
    coarse_from_world = np.linalg.inv(world_from_px @ np.diag([coarse, coarse, 1.0]))
    lo = np.array([-margin, -margin])
    hi = np.array(scene.size_m) + margin
    for _ in range(int(rng.integers(2, 4))):
        start, end = lo + rng.uniform(0, 1, 2) * (hi - lo), lo + rng.uniform(0, 1, 2) * (hi - lo)
        axis = int(rng.integers(2))
        start[axis], end[axis] = lo[axis], hi[axis]
        t = np.linspace(0, 1, 200)[:, None]
        along = end - start
        normal = np.array([-along[1], along[0]]) / float(np.linalg.norm(along))
        meander = rng.uniform(2, 6) * np.sin(2 * math.pi * rng.uniform(0.5, 2) * t
                                             + rng.uniform(0, 2 * math.pi))
        pts = start + t * along + meander * normal
        px = np.c_[pts, np.ones(len(pts))] @ coarse_from_world.T
        cv2.polylines(mask, [np.round(px[:, :2] * 16).astype(np.int32)], False, 255,
                      thickness=max(1, round(rng.uniform(0.8, 1.6) * per_m)),
                      lineType=cv2.LINE_AA, shift=4)
    soft = np.asarray(cv2.GaussianBlur(mask, (0, 0), 0.25 * per_m), dtype=np.float32) / 255
    path = np.clip(2.0 * soft - 0.4 + 0.3 * _value_noise(rng, (ch, cw), 0.4 * per_m), 0, 1)
    lush, pale, brown, dirt = (38, 100, 52), (62, 150, 112), (70, 118, 138), (92, 132, 160)
    planes = []
    for c in range(3):
        base = lush[c] + (pale[c] - lush[c]) * mix
        base += (brown[c] - base) * dry
        base += (dirt[c] - base) * path
        planes.append(base)
    small = np.clip(np.stack(planes, axis=2), 0, 255).astype(np.uint8)
    raster = to_u8(cv2.resize(small, (cw * coarse, ch * coarse),
                             interpolation=cv2.INTER_LINEAR)[:h, :w])
    del mix, dry, soft, path, planes, small

    # Detail at full resolution: clumps of tens of centimetres and blades of a pixel or two,
    # as a brightness offset (grey levels) shared by the three channels.
    half = rng.standard_normal((-(-h // 2), -(-w // 2)), dtype=np.float32)
    half = np.asarray(cv2.GaussianBlur(half, (0, 0), 0.05 / (2 * res)), dtype=np.float32)
    half *= np.float32(6.0 / max(float(half[::7, ::7].std()), 1e-6))
    clumps = cv2.resize(half, (half.shape[1] * 2, half.shape[0] * 2),
                        interpolation=cv2.INTER_LINEAR)[:h, :w]
    blades = rng.integers(-6, 7, size=(h, w), dtype=np.int16)
    detail = cv2.add(clumps, blades, dtype=cv2.CV_16S)
    raster = to_u8(cv2.add(raster, cv2.merge([detail, detail, detail]), dtype=cv2.CV_8U))
    del clumps, blades, detail

    px_from_world = np.linalg.inv(world_from_px)
    for item in scene.clutter:
        _draw_clutter(raster, item, px_from_world, 1.0 / res)
    return Mip(raster, world_from_px)


def _draw_clutter(raster: U8, item: Clutter, px_from_world: F64, px_per_m: float) -> None:
    """Blend ``item`` into the ground raster, anti-aliased, feathered by its softness."""
    poly = np.c_[_world_polygon(item), np.ones(96 if item.shape == "ellipse" else 4)]
    px = (poly @ px_from_world.T)[:, :2]
    feather = item.softness_m * px_per_m
    pad = math.ceil(3 * feather) + 2
    x0 = max(math.floor(px[:, 0].min()) - pad, 0)
    y0 = max(math.floor(px[:, 1].min()) - pad, 0)
    x1 = min(math.ceil(px[:, 0].max()) + pad + 1, raster.shape[1])
    y1 = min(math.ceil(px[:, 1].max()) + pad + 1, raster.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    mask = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    cv2.fillPoly(mask, [np.round((px - [x0, y0]) * 16).astype(np.int32)], 255,
                 lineType=cv2.LINE_AA, shift=4)
    alpha = mask.astype(np.float32) / 255
    if feather > 0:
        alpha = np.asarray(cv2.GaussianBlur(alpha, (0, 0), feather / 2), dtype=np.float32)
    roi = raster[y0:y1, x0:x1].astype(np.float32)
    color = np.array(item.color_bgr, dtype=np.float32)
    roi += (color - roi) * alpha[:, :, None]
    raster[y0:y1, x0:x1] = np.clip(roi + 0.5, 0, 255).astype(np.uint8)
