import pytest

from alligatr.mission.names import (
    NAME_PATTERN,
    YAML_WORDS,
    is_name,
    name_hint,
    name_problem,
    suggest_name,
)
from alligatr.mission.schema import mission_schema


@pytest.mark.parametrize("text", ["search", "rgv_b", "a", "x1_2", "true"])
def test_lower_case_words_are_names(text):
    assert is_name(text)


@pytest.mark.parametrize(("text", "problem"), [
    ("1", "is a number, not a name: names start with a letter"),
    (".inf", "is a number, not a name: names start with a letter"),
    ("2024-01-01", "is a date, not a name: names start with a letter"),
    ("2nd", "starts with '2': names start with a letter"),
    ("_x", "starts with '_': names start with a letter"),
    ("~", "is YAML's null (nothing), not a name"),
    ("null", "is YAML's null (nothing), not a name"),
    ("", "is empty"),
    ("on", "is YAML's true: written unquoted as a value, it would be a boolean, not a name"),
    ("No", "is YAML's false: written unquoted as a value, it would be a boolean, not a name"),
    ("Search", "has upper-case letters: names are lower case"),
    ("rgv.b", "holds '.', which a guard reads as a field of what comes before it"),
    ("rgv-b", "holds '-', which a guard reads as a minus"),
    ("rgv b", "holds a space"),
    ("café", "holds 'é', which is not an ASCII letter"),
    ("поиск", "holds 'п', which is not an ASCII letter"),
    ("rgv_b\n", "holds '\\n'"),
])
def test_what_keeps_a_text_from_being_a_name(text, problem):
    assert not is_name(text)
    assert name_problem(text) == problem


@pytest.mark.parametrize(("text", "suggestion"), [
    ("rgv.b", "rgv_b"), ("rgv b", "rgv_b"), ("Rgv.B", "rgv_b"), ("RGV_B", "rgv_b"),
    ("café", "cafe"), ("1", "phase_1"), ("2nd pass", "phase_2nd_pass"), ("on", "on_phase"),
    ("True", "true_phase"), ("_x", "x"), ("rgv_b\n", "rgv_b"),
    ("~", None), ("поиск", None), ("", None),
])
def test_a_suggested_name_is_a_name(text, suggestion):
    assert suggest_name(text, "phase") == suggestion
    if suggestion is not None:
        assert is_name(suggestion)


def test_a_suggested_name_is_not_one_already_taken():
    assert suggest_name("Search", "phase", ["search", "search_2"]) == "search_3"


def test_a_hint_without_a_spelling_gives_an_example_not_taken():
    hint = name_hint("~", "phase", "search", ["search"])
    assert "such as search_2:" in hint
    assert "wherever it is named" in hint
    assert "wherever" not in name_hint("Boundary", "safety_rule", "boundary",
                                       named_elsewhere=False)


def test_the_schema_checks_names_as_this_module_does():
    """Every name in mission.schema.json follows NAME_PATTERN and refuses the YAML words."""
    schema = mission_schema()
    props = schema["properties"]
    for section in ("targets", "sensors", "phases"):
        names = props[section]["propertyNames"]
        assert names["pattern"] == NAME_PATTERN, section
        assert names["not"] == {"enum": list(YAML_WORDS)}, section
        assert names["title"] == f"{section[:-1]} name"
        assert is_name(names["examples"][0])
    assert props["mission"]["pattern"] == NAME_PATTERN
    assert props["safety"]["items"]["properties"]["name"]["pattern"] == NAME_PATTERN
