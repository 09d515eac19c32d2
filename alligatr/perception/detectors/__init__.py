"""Detector plugins (entry-point group ``alligatr.detectors``): pixels to detections.

- ``blob`` (:class:`~alligatr.perception.detectors.blob.BlobDetector`): the ground vehicles by
  colour and shape, no identity.
- ``aruco`` (:class:`~alligatr.perception.detectors.aruco.ArucoDetector`): ArUco markers with their
  ids, corners and heading.
- :mod:`~alligatr.perception.detectors.windows`: what both share: a frame's image checked, and
  the search windows (:data:`Window`) clipped to it.

Importing this package or a plugin class imports neither numpy nor OpenCV (``validate`` builds
plugins offline); they are imported on the first ``detect``. Coordinates are
:class:`~alligatr.api.Detection`'s, counted from the top-left pixel's corner: OpenCV's
centre-origin results are shifted by half a pixel.
"""

from __future__ import annotations

from alligatr.perception.detectors.windows import Window

__all__ = ["Window"]
