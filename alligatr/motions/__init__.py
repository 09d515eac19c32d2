"""The built-in motion primitives, registered as ``alligatr.motions`` entry points."""
