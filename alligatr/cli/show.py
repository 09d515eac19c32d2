"""``alligatr-fsm show``: a mission's phases in order, with their motions and transitions."""

from __future__ import annotations

import argparse
from typing import TextIO

from alligatr.cli.output import EXIT_INVALID, EXIT_OK, Shown, print_diagnostics


def show(args: argparse.Namespace, out: TextIO) -> int:
    """The ``show`` command: validate the mission, then list its phases; the exit code."""
    from alligatr.registry import Registry
    from alligatr.units import LENGTH, TIME, format_quantity
    from alligatr.validation import validate_path

    out = Shown(out)  # type: ignore[assignment]

    registry = Registry()
    r = validate_path(args.file, registry)
    print_diagnostics(r.file, r.diagnostics, out, debug=args.debug)
    m = r.mission
    if m is None:
        e = len(r.errors)
        print(f"{r.file}: invalid: {e} error{'s' * (e != 1)}", file=out)
        return EXIT_INVALID
    f = m.field
    print(f"mission {m.name}: {m.description}".rstrip(": "), file=out)
    print(f"  field {format_quantity(f.width_m, LENGTH)} x {format_quantity(f.length_m, LENGTH)},"
          f" band {format_quantity(f.altitude_min_m, LENGTH)} to "
          f"{format_quantity(f.altitude_max_m, LENGTH)}, pad at "
          f"({format_quantity(f.home_m[0], LENGTH)}, {format_quantity(f.home_m[1], LENGTH)})",
          file=out)
    print(f"  targets in order: {', '.join(m.targets)}; time limit "
          f"{format_quantity(m.mission_time_s, TIME)} -> {m.timeout_phase}", file=out)
    for name, phase in m.phases.items():
        marks = [w for w, on in (("initial", name == m.initial), ("final", phase.final)) if on]
        motion = phase.motion.label
        params = _show_params(phase.motion, registry)
        collect = (f"; collects {phase.collect.kind} data on {phase.collect.target} with "
                   f"{phase.collect.sensor}" if phase.collect else "")
        print(f"\n{name}{' (' + ', '.join(marks) + ')' if marks else ''}: {motion}"
              f"{' with ' + params if params else ''}{collect}", file=out)
        for i, t in enumerate(m.transitions_from(name), 1):
            kind = f"[{t.name}] " if t.safety else ""
            focus = f"  (focus: {t.focus})" if t.focus else ""
            print(f"  {i}. {kind}-> {t.dest} when {t.when}{focus}", file=out)
    return EXIT_OK


def _show_params(ref: object, registry: object) -> str:
    """A plugin's parameters, quantities in SI units with their unit."""
    from alligatr.mission.model import PluginRef
    from alligatr.registry import Registry
    from alligatr.units import DIMENSIONS_BY_NAME, format_quantity

    assert isinstance(ref, PluginRef)
    assert isinstance(registry, Registry)
    props = registry.load(registry.find(ref.kind, ref.name, ref.distribution)).params_schema.get(
        "properties", {})
    parts = []
    for key, value in ref.params.items():
        if value is None:
            continue
        dim = props.get(key, {}).get("x-quantity")
        if dim and isinstance(value, float):
            parts.append(f"{key} {format_quantity(value, DIMENSIONS_BY_NAME[dim])}")
        else:
            parts.append(f"{key} {value}")
    return ", ".join(parts)
