"""The built-in motion primitives, registered as ``alligatr.motions`` entry points.

One per phase of the reference mission (report 2.3.4). Each class turns the drone's state,
the targets' estimates and its own tracked variables into a :class:`~alligatr.api.Setpoint`
once per planner tick. Everything is in the field frame: ENU metres with the origin at the
field's south-west corner, x east, y north, z up from the pad's ground; yaw in radians from
east, counter-clockwise; time in seconds from ``ctx.time_s``.

The camera looks straight down with the image's x-axis along the body's x-axis (the yaw
direction), so a sensor's ``fov_rad[0]`` spans ground along the yaw direction and
``fov_rad[1]`` across it. A sensor's ``mount_rad`` is not applied here.

No primitive clamps its setpoints: the engine passes every one through
:func:`alligatr.safety.clamp`, which is the only place the geofence is enforced. The legs
between the pad and the field (``climb``, ``return_home``) are marked ``transit``.

Modules:

- ``common``: the lifecycle base class, parameter schemas and checks, estimates.
- ``pad``: the legs between the pad and the field, ``climb`` and ``return_home``.
- ``search``: ``goto_center`` and the ``lawnmower`` search over the whole field.
- ``overhead``: directly over the focus target, ``trail`` and ``hold``.
- ``orbit``: a circle around the focus target.
- ``joint``: every estimated target in one footprint, from as low as possible.
"""

from alligatr.motions.joint import Joint
from alligatr.motions.orbit import Orbit
from alligatr.motions.overhead import Hold, Trail
from alligatr.motions.pad import Climb, ReturnHome
from alligatr.motions.search import GotoCenter, Lawnmower

__all__ = [
    "Climb",
    "GotoCenter",
    "Hold",
    "Joint",
    "Lawnmower",
    "Orbit",
    "ReturnHome",
    "Trail",
]
