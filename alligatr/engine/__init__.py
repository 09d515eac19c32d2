"""The mission engine: the phase machine, the phase vote, one planner tick, and the run loop.

- :mod:`alligatr.engine.machine`: the mission as a ``transitions`` machine (the only module
  that imports ``transitions``).
- :mod:`alligatr.engine.vote`: the seed's phase smoother.
- :mod:`alligatr.engine.core`: :class:`~alligatr.engine.core.Engine`, one planner tick from
  the vehicle's state and the tracker to a decision (phase, setpoint, events).
- :mod:`alligatr.engine.runner`: a whole run on the mock vehicle in a simulated world.
"""
