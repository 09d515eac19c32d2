from pathlib import Path

from alligatr.mission import yamlsrc
from alligatr.mission.schema import validate
from alligatr.validation import validate_text


def where(diagnostics):
    return [(d.code, d.span.line, d.span.col) for d in diagnostics]


def check(schema, text):
    doc = yamlsrc.parse(text, "p.yaml")
    assert doc.diagnostics == []
    return validate(schema, doc.data, doc.source)


NAMES = {"type": "object", "propertyNames": {"title": "leg name", "examples": ["north"],
                                             "pattern": "^[a-z][a-z0-9_]*$"}}


def test_a_refused_key_is_reported_at_the_key_not_at_its_mapping():
    [d] = check(NAMES, "north: 1\neast: 2\n\n  # a comment\nSouth.West: 3\n")
    assert where([d]) == [("E104", 5, 1)]
    assert d.message == "leg name 'South.West' has upper-case letters: names are lower case"
    assert d.hint.startswith("rename it south_west, here and wherever it is named")


def test_a_key_refused_by_another_rule_is_reported_at_the_key_too():
    schema = {"type": "object", "propertyNames": {"maxLength": 3}}
    [d] = check(schema, "abc: 1\nabcd: 2\n")
    assert where([d]) == [("E103", 2, 1)]
    assert "'abcd'" in d.message


def test_dollar_is_the_end_of_the_text_as_in_json_schema():
    # Python's $ also matches before a final line break; JSON Schema's (ECMA 262) does not.
    assert where(check(NAMES, '"north\\n": 1\n')) == [("E104", 1, 1)]
    schema = {"type": "object", "properties": {"a": {"pattern": "^[$]x$"}}}
    assert check(schema, "a: $x\n") == []
    assert where(check(schema, 'a: "$x\\n"\n')) == [("E103", 1, 4)]


def test_a_mission_name_is_checked_where_it_stands():
    text = (Path(__file__).parents[2] / "missions" / "alligatr.yaml").read_text(encoding="utf-8")
    line = text.splitlines().index("mission: alligatr") + 1
    result = validate_text(text.replace("mission: alligatr", "mission: Alligatr.2"), "m.yaml")
    [d] = result.diagnostics
    assert where([d]) == [("E104", line, 10)]
    assert d.message == "mission name 'Alligatr.2' has upper-case letters: names are lower case"
    assert "rename it alligatr_2:" in d.hint
