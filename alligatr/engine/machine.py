"""The mission as a ``transitions`` state machine: one state per phase.

This is the only module that imports ``transitions``. The machine does not evaluate guards:
the engine evaluates the compiled guards itself (a table of closures costs a fortieth of what
``transitions`` conditions would, ``benchmarks/``) and asks the machine to carry out the one
transition that fires, so the machine's job is the bookkeeping of a state machine done right:
one trigger per declared transition, valid only from its source phase, and the exit and entry
callbacks run in order around every change of state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from transitions import EventData, Machine, MachineError, State

from alligatr.mission.model import Mission, Transition

__all__ = ["MachineError", "PhaseMachine", "trigger_name"]


def trigger_name(t: Transition) -> str:
    """The machine's trigger for a transition: unique per source phase and place."""
    kind = f"safety_{t.name}" if t.safety else str(t.index)
    return f"go_{t.source}_{kind}"


class _Model:
    """The object the machine drives; its ``state`` is the current phase."""

    state: str


class PhaseMachine:
    """The phases of ``mission`` and their transitions, with entry and exit callbacks.

    Args:
        mission: The loaded mission.
        on_exit: Called with the phase being left and the transition taking the machine out.
        on_enter: Called with the phase entered and the transition that entered it.
    """

    def __init__(self, mission: Mission, on_exit: Callable[[str, Transition], None],
                 on_enter: Callable[[str, Transition], None]) -> None:
        self._on_exit = on_exit
        self._on_enter = on_enter
        self.model = _Model()
        states = [State(name, on_enter=[self._entered], on_exit=[self._left])
                  for name in mission.phases]
        self._machine = Machine(model=self.model, states=states, initial=mission.initial,
                                auto_transitions=False, send_event=True,
                                ignore_invalid_triggers=False, queued=False)
        # Each transition's bound trigger, looked up once: by identity, as the engine passes
        # the mission's own Transition objects.
        self._triggers: dict[int, Callable[..., Any]] = {}
        for phase in mission.phases:
            for t in mission.transitions_from(phase):
                name = trigger_name(t)
                self._machine.add_transition(name, t.source, t.dest)
                self._triggers[id(t)] = getattr(self.model, name)

    @property
    def phase(self) -> str:
        """The current phase."""
        return self.model.state

    def fire(self, transition: Transition) -> None:
        """Carry out ``transition`` (from the current phase), running its callbacks.

        Raises:
            MachineError: ``transition`` does not leave the current phase (``transitions``'
                error, re-exported here).
        """
        trigger = self._triggers.get(id(transition))
        if trigger is None:  # an equal transition that is not the mission's own object
            trigger = getattr(self.model, trigger_name(transition))
        trigger(transition=transition)

    def _left(self, event: EventData) -> None:
        t: Transition = event.kwargs["transition"]
        self._on_exit(t.source, t)

    def _entered(self, event: EventData) -> None:
        t: Transition = event.kwargs["transition"]
        self._on_enter(t.dest, t)
