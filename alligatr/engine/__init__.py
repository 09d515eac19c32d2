"""The mission engine: the phase machine, the phase vote, and one planner tick.

- :mod:`alligatr.engine.machine`: the mission as a ``transitions`` machine (the only module
  that imports ``transitions``).
- :mod:`alligatr.engine.vote`: the seed's phase smoother.
- :mod:`alligatr.engine.core`: :class:`~alligatr.engine.core.Engine`, one planner tick from
  the vehicle's state and the tracker to a decision (phase, setpoint, events).
- :mod:`alligatr.engine.runner`: the run loop's former home (it is :mod:`alligatr.run`
  now), kept for code written against it.
"""

