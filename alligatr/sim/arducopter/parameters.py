"""ArduCopter's defaults for the parameters the simulation keeps (``docs/arducopter.md``)."""

from __future__ import annotations

from collections.abc import Mapping

DEFAULTS: Mapping[str, float] = {
    "ARMING_CHECK": 1.0,  # all checks
    "BATT_CAPACITY": 3300.0,  # mAh
    "BATT_CRT_MAH": 0.0,
    "BATT_CRT_VOLT": 0.0,  # V; 0 disables
    "BATT_FS_CRT_ACT": 0.0,  # 0 none, 1 Land, 2 RTL, ...
    "BATT_FS_LOW_ACT": 0.0,
    "BATT_LOW_MAH": 0.0,
    "BATT_LOW_VOLT": 10.5,  # V (Copter's default)
    "BATT_MONITOR": 0.0,  # 0 disabled (many boards' own defaults set 4)
    "DISARM_DELAY": 10.0,  # s
    "FENCE_ACTION": 1.0,  # RTL or Land
    "FENCE_ALT_MAX": 100.0,  # m
    "FENCE_ALT_MIN": -10.0,  # m
    "FENCE_ENABLE": 0.0,
    "FENCE_MARGIN": 2.0,  # m
    "FENCE_RADIUS": 300.0,  # m
    "FENCE_TYPE": 7.0,  # ceiling, circle, polygon
    "FS_EKF_ACTION": 1.0,  # Land
    "FS_EKF_THRESH": 0.8,
    "FS_GCS_ENABLE": 0.0,
    "FS_GCS_TIMEOUT": 5.0,  # s
    "FS_OPTIONS": 16.0,  # continue in pilot-controlled modes on a GCS failsafe
    "FS_THR_ENABLE": 1.0,  # always RTL
    "LAND_ALT_LOW": 1000.0,  # cm
    "LAND_SPEED": 50.0,  # cm/s
    "LAND_SPEED_HIGH": 0.0,  # cm/s; 0 uses WPNAV_SPEED_DN
    "MAV_GCS_SYSID": 255.0,  # the ground station (SYSID_MYGCS before 4.7)
    "MOT_SPOOL_TIME": 0.5,  # s
    "RTL_ALT": 1500.0,  # cm
    "RTL_ALT_FINAL": 0.0,  # cm; 0 lands
    "RTL_CLIMB_MIN": 0.0,  # cm
    "RTL_CONE_SLOPE": 3.0,
    "RTL_LOIT_TIME": 5000.0,  # ms
    "RTL_SPEED": 0.0,  # cm/s; 0 uses WPNAV_SPEED
    "WPNAV_SPEED": 1000.0,  # cm/s
    "WPNAV_SPEED_DN": 150.0,  # cm/s
    "WPNAV_SPEED_UP": 250.0,  # cm/s
}
"""ArduCopter's defaults for the parameters the simulation keeps (units as ArduCopter's).

A fresh ArduCopter has no ground-station, battery or fence failsafe:
:func:`alligatr.vehicles.preflight.check` refuses to fly it."""
