"""``alligatr-fsm validate``: check mission files like a compiler, as text or JSON."""

from __future__ import annotations

import argparse
import json
from typing import TextIO

from alligatr.cli.output import EXIT_INVALID, EXIT_OK, print_diagnostics


def validate(args: argparse.Namespace, out: TextIO) -> int:
    """The ``validate`` command: check each file, print what is wrong; the exit code."""
    from alligatr.registry import Registry
    from alligatr.validation import validate_path

    registry = Registry()
    results = [validate_path(f, registry) for f in args.files]
    invalid = False
    reports = []
    for r in results:
        errors = len(r.errors) + (len(r.warnings) if args.strict else 0)
        invalid = invalid or errors > 0
        reports.append((r, errors == 0))
    if args.format == "json":
        payload = {
            "valid": not invalid,
            "strict": args.strict,
            "files": [_summary_json(r, ok) for r, ok in reports],
            "diagnostics": [
                _strictify(d.as_json(), args.strict)
                for r, _ in reports for d in r.diagnostics
            ],
        }
        json.dump(payload, out, indent=2)
        out.write("\n")
        return EXIT_INVALID if invalid else EXIT_OK
    for r, ok in reports:
        print_diagnostics(r.file, r.diagnostics, out, debug=args.debug, strict=args.strict)
        if ok and not args.quiet:
            print(_summary_line(r), file=out)
        elif not ok:
            e, w = len(r.errors), len(r.warnings)
            if args.strict:  # the warnings were printed as errors; count them so
                e, w = e + w, 0
            parts = [f"{e} error{'s' * (e != 1)}"] + ([f"{w} warning{'s' * (w != 1)}"] if w
                                                     else [])
            print(f"{r.file}: invalid: {', '.join(parts)}", file=out)
    return EXIT_INVALID if invalid else EXIT_OK


def _strictify(d: dict[str, object], strict: bool) -> dict[str, object]:
    if strict and d.get("severity") == "warning":
        return {**d, "severity": "error"}
    return d


def _summary_line(r: object) -> str:
    from alligatr.mission.loader import LoadResult

    assert isinstance(r, LoadResult)
    assert r.mission is not None
    m = r.mission
    own = sum(len(p.transitions) for p in m.phases.values())
    safety = m.transition_count - own
    kinds = sorted({p.name for p in m.plugins})
    warn = len(r.warnings)
    tail = f", {warn} warning{'s' * (warn != 1)}" if warn else ""
    return (f"{r.file}: ok: mission {m.name!r}: {len(m.phases)} phases, {own} transitions "
            f"(+{safety} from {len(m.safety)} safety rule{'s' * (len(m.safety) != 1)}), "
            f"{len(kinds)} plugin{'s' * (len(kinds) != 1)} "
            f"({', '.join(kinds)}){tail}")


def _summary_json(r: object, ok: bool) -> dict[str, object]:
    from alligatr.mission.loader import LoadResult

    assert isinstance(r, LoadResult)
    out: dict[str, object] = {"file": r.file, "valid": ok, "errors": len(r.errors),
                              "warnings": len(r.warnings)}
    if r.mission is not None:
        m = r.mission
        out.update({
            "mission": m.name,
            "phases": list(m.phases),
            "transitions": sum(len(p.transitions) for p in m.phases.values()),
            "safety_transitions": m.transition_count - sum(len(p.transitions)
                                                           for p in m.phases.values()),
            "plugins": [{"kind": p.kind, "name": p.name} for p in m.plugins],
        })
    return out
