"""JSON Schema checking with quantities, and the diagnostics that point at the source.

Schemas (the mission's own, ``mission.schema.json``, and each plugin's ``params_schema``) mark
a physical quantity with the keyword ``"x-quantity"``, whose value is a dimension name
(``length``, ``time``, ``speed``, ``angle``, ``frequency``, ``angular rate``,
``acceleration``, ``number``). Optional ``"x-min"``, ``"x-max"`` and ``"x-exclusive-min"``
bound it, in SI units: outside them the value is impossible for a multicopter mission (an
error, E103). ``"x-usual-min"`` and ``"x-usual-max"`` bound what is usual: outside them the
value is possible but more likely a slip of the unit or the decimal point (a warning, W103).
``"x-why"`` says, in a few words, where the bounds come from, and ``"x-usual-why"`` where the
usual range does when that is another reason; they begin the diagnostics' hints.
:func:`validate` reports every problem as a located
:class:`~alligatr.errors.Diagnostic`; :func:`convert` then turns quantity strings into SI
floats and fills in defaults.

Modules:

- ``keywords``: the quantity keywords and the validator that checks them, the published
  mission schema, :func:`quantity_property` and :func:`range_text`.
- ``diagnostics``: :func:`validate`, each schema error as a located diagnostic in words.
- ``conversion``: :func:`convert` and :func:`resolve_params`, valid data in SI units.
"""

from alligatr.mission.schema.conversion import convert, resolve_params
from alligatr.mission.schema.diagnostics import validate
from alligatr.mission.schema.keywords import (
    Schema,
    check_schema,
    mission_schema,
    quantity_property,
    range_text,
    unknown_dimensions,
    validator_for,
)

__all__ = [
    "Schema",
    "check_schema",
    "convert",
    "mission_schema",
    "quantity_property",
    "range_text",
    "resolve_params",
    "unknown_dimensions",
    "validate",
    "validator_for",
]
