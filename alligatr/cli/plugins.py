"""``alligatr-fsm plugins``: the installed plugins by kind, with the distribution of each."""

from __future__ import annotations

import argparse
import json
from typing import TextIO

from alligatr.cli.output import EXIT_OK


def list_plugins(args: argparse.Namespace, out: TextIO) -> int:
    """The ``plugins`` command: list the installed plugins, as text or JSON; the exit code."""
    from alligatr.errors import PluginError
    from alligatr.registry import KINDS, Registry

    registry = Registry()
    listing: dict[str, list[dict[str, object]]] = {}
    broken = False
    for kind in KINDS:
        rows = []
        for name, infos in registry.available(kind).items():
            for info in infos:
                row: dict[str, object] = {"name": name, "distribution": info.distribution,
                                          "version": info.version, "value": info.value,
                                          "ambiguous": len(infos) > 1}
                try:
                    row["description"] = registry.load(info).description
                except PluginError as exc:
                    broken = True
                    row["error"] = str(exc)
                    if args.debug and exc.details:
                        row["details"] = exc.details
                rows.append(row)
        listing[kind] = rows
    if args.format == "json":
        json.dump(listing, out, indent=2)
        out.write("\n")
        return EXIT_OK
    for kind, rows in listing.items():
        print(f"{kind}:", file=out)
        if not rows:
            print("  (none installed)", file=out)
            continue
        width = max(len(str(r["name"])) for r in rows)
        for r in rows:
            source = f"{r['distribution']} {r['version']}"
            text = r.get("description") or f"BROKEN: {r.get('error')}"
            flag = "  [ambiguous: pin distribution:name]" if r["ambiguous"] else ""
            print(f"  {str(r['name']).ljust(width)}  {text}  ({source}){flag}", file=out)
            if r.get("details"):
                for line in str(r["details"]).rstrip().splitlines():
                    print(f"    | {line}", file=out)
    if broken and not args.debug:
        print("some plugins are broken; --debug shows why", file=out)
    return EXIT_OK
