"""MAVLink's numbers (common.xml) that ArduCopter's logic answers in, without pymavlink.

Command results, text severities and landed states, and the arming command's force magic;
the tests check them against pymavlink's.
"""

from __future__ import annotations

# MAVLink's numbers (common.xml), checked against pymavlink's in the tests.
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
CRITICAL, WARNING, NOTICE, INFO = 2, 4, 5, 6
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4
FORCE_ARM, FORCE_ARM_DISARM = 2989, 21196  # MAV_CMD_COMPONENT_ARM_DISARM's param2 magic
