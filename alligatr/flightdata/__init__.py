"""Flight data: the flight file, its recorder, reader, package, replay and resume."""
