"""Every diagnostic code, with a title and an explanation.

``docs/diagnostics.md`` is generated from this table, and a test checks that every code the
source emits is listed here. Codes never change meaning; retired codes are not reused.
E-codes are errors, W-codes warnings (``--strict`` makes them errors).
"""

from __future__ import annotations

CODES: dict[str, tuple[str, str]] = {
    # Reading the file
    "E001": ("cannot read file", "The path does not exist, is a directory or is unreadable."),
    "E002": ("file too large", "Mission files are limited to 1 MiB."),
    "E003": ("not UTF-8", "Mission files are UTF-8 text."),
    "E004": ("YAML syntax", "The file is not well-formed YAML."),
    "E005": ("YAML too large when expanded", "Aliases expand past the node limit, nest too "
             "deeply, or refer to themselves."),
    "E006": ("not one mission", "The file is empty, holds several documents, or its top level "
             "is not a mapping."),
    "E007": ("YAML tag not allowed", "Tags such as !!python/object are refused: mission files "
             "hold plain values only."),
    "E008": ("bad mapping key", "Keys are plain words; '<<' merges mappings only."),
    "E009": ("duplicate key", "A key appears twice in one mapping; YAML would silently keep "
             "the last. Both places are shown."),
    "E010": ("boolean spelled as a word", "yes, no, on and off are booleans in YAML 1.1 (which "
             "PyYAML reads) and text in YAML 1.2: write true or false, or quote the word."),
    # Shape and values
    "E100": ("missing key", "A required key is absent."),
    "E101": ("unknown key", "A key the schema does not define; often a misspelling."),
    "E102": ("wrong type", "A value of the wrong kind (a list where a mapping belongs, say)."),
    "E103": ("bad value", "A value outside its allowed set or range: one that is impossible for "
             "a multicopter mission, such as an altitude band reaching 60 km or a planner "
             "ticking every 10 s. docs/mission-file.md gives every quantity's range."),
    "W103": ("unusual value", "A value that is possible but unusual for a multicopter mission, "
             "often a slip of the unit or the decimal point: a band above 120 m (400 ft), a "
             "speed above 10 m/s, a time limit longer than a battery lasts."),
    "E104": ("bad name", "A phase, target, sensor, safety rule or mission name that is not a "
             "lower-case word: a letter, then lower-case letters, digits and _ (no capitals, "
             "dots, spaces or accents, and not a word YAML reads as a boolean or null). The "
             "hint suggests a spelling."),
    "E110": ("unknown unit", "The unit is not one alligatr knows."),
    "E111": ("wrong kind of quantity", "A quantity of the wrong dimension, such as a time where "
             "a length belongs, or text that is not a quantity."),
    "E112": ("missing unit", "A bare number where a quantity needs a unit: write 30 ft, not 30."),
    # Mission structure
    "E200": ("reserved name", "A target or phase name clashes with a signal group such as "
             "drone or focus."),
    "E201": ("unknown phase", "initial, final, a safety rule or limits.then names no phase."),
    "E202": ("initial phase is final", "The mission would end before it starts."),
    "E203": ("transition target is not a phase", "A transition's to: names no phase."),
    "E204": ("unknown sensor", "A phase collects with, or a primitive uses, a sensor the "
             "mission does not declare."),
    "E205": ("unknown target", "collect.target or focus names no target."),
    "E206": ("final phase has transitions", "Final phases end the mission; they have no "
             "outgoing transitions."),
    "E207": ("no way to finish", "From this phase no final phase can be reached, other than by "
             "the time limit: the mission would be stuck."),
    "E208": ("time limit leads to a non-final phase", "limits.then must be a final phase."),
    "E209": ("bad vote", "The vote's majority must be more than half its window and no more "
             "than the window."),
    "E210": ("duplicate marker", "Two targets carry the same marker id."),
    "E211": ("too many safety transitions", "Each safety rule (and the time limit) is a "
             "transition of every phase it covers; together they may make at most 100,000."),
    "W201": ("unreachable phase", "No transition leads to this phase from the initial phase."),
    "W202": ("only safety exits", "A non-final phase with no transitions of its own: only a "
             "safety rule or the time limit can leave it."),
    "W203": ("focus may be unset", "The phase reads focus.*, collects for the focus or flies a "
             "primitive that follows it, but can be entered before any transition sets a "
             "focus."),
    "W206": ("localizer never used", "A camera's localizers are tried in order and an earlier "
             "one accepts every detection, so this one never gets any: put the ones that take "
             "only some detections (aruco_scale) first."),
    # Guards
    "E300": ("guard syntax", "The guard is not a well-formed expression."),
    "E301": ("unknown name", "The guard reads a name that is not in the signal catalogue."),
    "E302": ("type or unit mismatch", "Incompatible operands: a length compared with a time, a "
             "condition with a number, a number without its unit."),
    "E303": ("guard is not a condition", "A guard must be true or false."),
    "E304": ("not allowed in a guard", "A construct outside the guard language: text, lambda, "
             "comprehensions, private names, calls outside the function list, ** ..."),
    "E305": ("guard too large", "The guard exceeds a size, nesting or magnitude limit."),
    "E306": ("bad function call", "An unknown function, or the wrong number of arguments."),
    "E307": ("division by zero", "The guard divides by a constant that is zero, so the "
             "quotient, and any comparison of it, is never known."),
    "W301": ("transition can never fire", "Whenever its guard is true, the guard of an earlier "
             "transition of the phase (or of a safety rule, checked first) is true too."),
    "W302": ("overlapping guards", "Two transitions of a phase can both be true and lead to "
             "different phases; the declared order decides. Make the guards exclusive to say "
             "which you mean."),
    "W303": ("guard never true", "The guard is false whatever the signals, so its transition "
             "(or safety rule) can never fire."),
    "W306": ("comparison decided by a signal's range", "The signal's range (docs/guards.md) "
             "makes the comparison always or never true: drone.battery is a fraction from 0 "
             "to 1, so drone.battery < 20 always holds (20 % is 0.2); drone.heading > 400 deg "
             "never does; held(c, d) with d longer than the time limit never fires."),
    "W304": ("safety rule always true", "The rule's guard is true whenever its signals are "
             "known, so every phase it covers would leave at once."),
    "W305": ("safety rule leaves its own destination", "The rule covers the phase it leads to, "
             "so while it holds that phase is entered again on every tick."),
    "W307": ("guard analysis incomplete", "A phase has more than ten pairs of overlapping "
             "guards, and the search for more stopped there; or the analysis of a phase's "
             "guards, or of the whole mission's, stopped at its limit of steps. The message says "
             "what was left unchecked."),
    # Plugins
    "E400": ("unknown plugin", "No installed distribution offers a plugin of that name."),
    "E401": ("bad plugin parameters", "The parameters do not match the plugin's schema."),
    "E402": ("plugin failed", "The plugin could not be imported or built; --debug shows the "
             "traceback."),
    "E403": ("ambiguous plugin", "Two distributions offer the name; pin one as "
             "distribution:name."),
    "E404": ("parameter does not fit the mission", "A well-formed parameter that contradicts "
             "the mission, such as an altitude outside the band."),
    # Geometry
    "E500": ("launch pad inside the field", "The pad must be outside the field (FR 3)."),
    "E501": ("launch pad too close", "The pad is closer to the field than the standoff."),
    "E503": ("launch pad too far", "The pad is more than 10 km from the field: beyond any "
             "multicopter's reach, and surely a slip of the unit."),
    "W503": ("launch pad far away", "The pad is more than 1 km from the field, beyond a "
             "pilot's sight of the copter (the operator must be able to take over)."),
    "W504": ("altitude within the altimeter's error of the band's edge", "A phase's motion "
             "flies closer to the altitude band's bottom or top than the altimeter's one-sigma "
             "error (navigation.altitude_sigma). The true altitude is the flown one minus that "
             "error, so on many flights it is outside the band: fly at least that far inside."),
    "E502": ("bad altitude band", "The band's bottom must be above the ground and below its "
             "top."),
    # Cameras
    "E600": ("cannot read calibration file", "A sensor's calibration: names no file, or one "
             "that is not there (the path is relative to the mission file's directory), a "
             "directory, or a file that cannot be read."),
    "E601": ("bad calibration", "The calibration file is not an OpenCV calibration: OpenCV "
             "cannot parse it, it lacks camera_matrix, image_width or image_height, or its "
             "values make no camera (a focal length that is not positive, a distortion vector "
             "of a length OpenCV has none of)."),
    "E602": ("calibration of another image size", "The calibration's image size is not the "
             "sensor's resolution: a lens calibrated in one mode of the sensor does not map "
             "the pixels of another. Fly the mode it was calibrated in, or calibrate (or scale "
             "the calibration of a binned mode) at the resolution flown."),
    "W603": ("field of view unlike the calibration's", "The sensor's fov is more than 1 deg "
             "from its calibration's (through the principal point, the distortion undone): "
             "the motion primitives would plan with a footprint the camera does not have."),
}
