from pathlib import Path

import pytest
import yaml
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from alligatr.mission import yamlsrc
from alligatr.mission.yamlsrc import compose as composing


def parse(text):
    return yamlsrc.parse(text, "m.yaml")


def test_values_and_keys_keep_their_one_based_line_and_column():
    doc = parse("a:\n  b: [1, 2]\n  c: hello\n")
    assert doc.data == {"a": {"b": [1, 2], "c": "hello"}}
    assert (doc.source.keys[("a", "c")].line, doc.source.keys[("a", "c")].col) == (3, 3)
    assert (doc.source.values[("a", "b", 1)].line, doc.source.values[("a", "b", 1)].col) == (2, 10)


def test_a_duplicate_key_reports_both_places():
    doc = parse("a: 1\nb: 2\na: 3\n")
    [d] = doc.diagnostics
    assert d.code == "E009"
    assert (d.span.line, d.span.col) == (3, 1)
    assert (d.related[0].span.line, d.related[0].span.col) == (1, 1)


def test_python_tags_are_refused_and_never_constructed():
    doc = parse("a: !!python/object/apply:os.system ['touch /tmp/alligatr_yaml_marker']\n")
    assert [d.code for d in doc.diagnostics] == ["E007"]
    assert doc.data == {"a": None}


def test_a_billion_laughs_is_stopped_at_the_node_limit():
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, 9):
        refs = ", ".join([f"*a{i - 1}"] * 9)
        lines.append(f"a{i}: &a{i} [{refs}]")
    doc = parse("\n".join(lines) + "\n")
    assert doc.data is None
    assert [d.code for d in doc.diagnostics] == ["E005"]


def test_a_recursive_alias_is_refused():
    doc = parse("a: &x [*x]\n")
    assert doc.data is None
    assert [d.code for d in doc.diagnostics] == ["E005"]
    assert "recursive" in doc.diagnostics[0].message


def test_small_aliases_and_merges_are_allowed():
    doc = parse("base: &b {x: 1, y: 2}\nc:\n  <<: *b\n  y: 3\nd: *b\n")
    assert doc.diagnostics == []
    assert doc.data["c"] == {"x": 1, "y": 3}
    assert doc.data["d"] == {"x": 1, "y": 2}


def test_a_syntax_error_is_located():
    doc = parse("a: [1, 2\nb: 3\n")
    [d] = doc.diagnostics
    assert d.code == "E004"
    assert d.span.line == 2


def test_keys_stay_text_as_written():
    doc = parse("yes: 1\n1: 2\n")
    assert doc.data == {"yes": 1, "1": 2}


def test_empty_and_multi_document_files_are_refused():
    assert [d.code for d in parse("").diagnostics] == ["E006"]
    assert [d.code for d in parse("a: 1\n---\nb: 2\n").diagnostics] == ["E006"]


def test_read_file_refuses_large_and_non_utf8_files(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (yamlsrc.MAX_FILE_BYTES + 1))
    assert [d.code for d in yamlsrc.read_file(big)[1]] == ["E002"]
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"a: 1\nb: \xff\n")
    text, diags = yamlsrc.read_file(bad)
    assert text is None
    assert [(d.code, d.span.line, d.span.col) for d in diags] == [("E003", 2, 4)]
    assert [d.code for d in yamlsrc.read_file(tmp_path / "missing.yaml")[1]] == ["E001"]
    assert [d.code for d in yamlsrc.read_file(tmp_path)[1]] == ["E001"]


def test_deep_nesting_is_refused_without_a_recursion_error():
    doc = parse("a: " + "[" * 5000 + "]" * 5000 + "\n")
    assert doc.data is None
    [d] = doc.diagnostics
    # `a`'s list is level 1, so level 65 is the 65th bracket, at column 4 + 64.
    assert (d.code, d.span.line, d.span.col) == ("E005", 1, 68)


def where(doc):
    return [(d.code, d.span.line, d.span.col) for d in doc.diagnostics]


def test_deep_flow_nesting_is_reported_at_the_bracket_past_the_limit():
    levels = yamlsrc.MAX_DEPTH
    lines = ["mission: x"] * 19 + ["deep: " + "{a: " * 1000 + "1" + "}" * 1000]
    doc = parse("\n".join(lines) + "\n")
    assert where(doc) == [("E005", 20, 7 + 4 * levels)]
    assert str(yamlsrc.MAX_DEPTH) in doc.diagnostics[0].hint
    # One level less is read.
    assert parse("deep: " + "[" * (levels - 1) + "]" * (levels - 1) + "\n").diagnostics == []


def test_deep_block_nesting_is_reported_at_the_key_past_the_limit():
    # Mappings nested one space further each line: `k1:` is level 1, `k65:` level 65.
    lines = [" " * i + f"k{i}:" for i in range(700)] + [" " * 700 + "x"]
    doc = parse("\n".join(lines) + "\n")
    assert where(doc) == [("E005", 66, 66)]


def test_a_scalar_past_the_limit_is_reported_where_it_stands():
    levels = yamlsrc.MAX_DEPTH
    doc = parse("a: " + "[" * levels + "x" + "]" * levels + "\n")
    assert where(doc) == [("E005", 1, 4 + levels)]
    doc = parse("a: " + "{k: " * (levels - 1) + "{k: x}" + "}" * (levels - 1) + "\n")
    assert where(doc) == [("E005", 1, 4 + 4 * levels)]


def test_nesting_through_aliases_is_still_bounded():
    half = yamlsrc.MAX_DEPTH // 2 + 1
    doc = parse("a: &a " + "[" * half + "]" * half + "\nb: " + "[" * half + "*a"
                + "]" * half + "\n")
    assert doc.data is None
    assert [d.code for d in doc.diagnostics] == ["E005"]


def test_more_nodes_than_the_limit_without_aliases_does_not_blame_aliases():
    doc = parse("a: [" + ", ".join(["0"] * yamlsrc.MAX_NODES) + "]\n")
    assert doc.data is None
    [d] = doc.diagnostics
    assert d.code == "E005"
    assert d.message == f"document has more than {yamlsrc.MAX_NODES} nodes"
    assert "alias" not in d.message + d.hint
    assert "small" in d.hint


def test_more_nodes_than_the_limit_through_aliases_blames_aliases():
    doc = parse("a: &a [" + ", ".join(["0"] * 200) + "]\nb: [" + ", ".join(["*a"] * 200) + "]\n")
    [d] = doc.diagnostics
    assert d.code == "E005"
    assert "aliases" in d.message
    assert "*name" in d.hint


# -- char_span: the exact place of each character of a scalar -------------------------------


def place(doc, path, offset):
    span = doc.source.char_span(path, offset)
    return span.line, span.col


def places(doc, path, value):
    """(character, line, column) of each character of ``value``, the scalar at ``path``."""
    assert doc.source.scalars[path][0] == value
    return [(ch, *place(doc, path, k)) for k, ch in enumerate(value)]


def test_char_span_on_one_line_plain_and_quoted():
    doc = parse("when: a and b\nq: 'it''s x'\nd: \"a\\tb\\\"c\"\n")
    assert place(doc, ("when",), 0) == (1, 7)
    assert place(doc, ("when",), 6) == (1, 13)
    assert place(doc, ("when",), 7) == (1, 14)  # just past the end
    # '' is one quote; the characters after it stand one column further right.
    assert places(doc, ("q",), "it's x") == [
        ("i", 2, 5), ("t", 2, 6), ("'", 2, 7), ("s", 2, 9), (" ", 2, 10), ("x", 2, 11)]
    assert place(doc, ("q",), 6) == (2, 12)  # the closing quote
    # An escape's character stands at its backslash.
    assert places(doc, ("d",), 'a\tb"c') == [
        ("a", 3, 5), ("\t", 3, 6), ("b", 3, 8), ('"', 3, 9), ("c", 3, 11)]


def test_char_span_on_a_plain_scalar_over_several_lines():
    text = "when: held(a,\n    b)  and\n\n  c\n"
    doc = parse(text)
    got = places(doc, ("when",), "held(a, b)  and\nc")
    assert got[7] == (" ", 1, 14)  # the folded line break
    assert got[8] == ("b", 2, 5)
    assert got[10:12] == [(" ", 2, 7), (" ", 2, 8)]  # spaces inside a line stay
    assert got[15] == ("\n", 3, 1)  # a blank line is the line break it stands for
    assert got[16] == ("c", 4, 3)


def test_char_span_on_double_quoted_escapes_and_an_escaped_line_break():
    text = 'when: "\\x41\\u0020\\U0001F600\\\\ x\\\n   y\n  z"\n'
    doc = parse(text)
    assert places(doc, ("when",), "A 😀\\ xy z") == [
        ("A", 1, 8), (" ", 1, 12), ("😀", 1, 18), ("\\", 1, 28), (" ", 1, 30),
        ("x", 1, 31), ("y", 2, 4), (" ", 2, 5), ("z", 3, 3)]


def test_char_span_on_single_quotes_over_several_lines():
    doc = parse("when: 'a''\n   b'\n")
    assert places(doc, ("when",), "a' b") == [("a", 1, 8), ("'", 1, 9), (" ", 1, 11),
                                               ("b", 2, 4)]


def test_char_span_on_literal_and_folded_block_scalars():
    text = ("p:\n"
            "  - when: |\n"
            "      a and\n"
            "        b\n"
            "  - when: >-\n"
            "      c\n"
            "      d\n"
            "\n"
            "      e\n"
            "  - when: |2+\n"
            "       f\n"
            "\n"
            "x: 1\n")
    doc = parse(text)
    assert places(doc, ("p", 0, "when"), "a and\n  b\n") == [
        ("a", 3, 7), (" ", 3, 8), ("a", 3, 9), ("n", 3, 10), ("d", 3, 11), ("\n", 3, 12),
        (" ", 4, 7), (" ", 4, 8), ("b", 4, 9), ("\n", 4, 10)]
    assert places(doc, ("p", 1, "when"), "c d\ne") == [
        ("c", 6, 7), (" ", 6, 8), ("d", 7, 7), ("\n", 8, 1), ("e", 9, 7)]
    # An explicit indentation of 2 inside the sequence's item keeps the third space.
    assert places(doc, ("p", 2, "when"), " f\n\n") == [
        (" ", 11, 7), ("f", 11, 8), ("\n", 11, 9), ("\n", 12, 1)]


def test_char_span_counts_lines_as_editors_do_with_crlf():
    doc = parse("a: 1\r\nwhen: >\r\n  x\r\n  y\r\n")
    assert places(doc, ("when",), "x y\n") == [("x", 3, 3), (" ", 3, 4), ("y", 4, 3),
                                               ("\n", 4, 4)]


def test_char_span_of_an_alias_is_in_the_anchors_text():
    doc = parse("a: &g 'x  y'\nb: [*g]\nc: !!str z\n")
    assert place(doc, ("b", 0), 3) == (1, 11)
    assert place(doc, ("c",), 0) == (3, 10)


def test_char_span_falls_back_to_the_value_start_where_it_cannot_follow_the_text():
    doc = parse("a:\n  b: hello\n")
    assert place(doc, ("a",), 2) == (2, 3)  # a mapping
    assert place(doc, ("a", "b"), -1) == (2, 6)
    doc.source.scalars[("a", "b")] = ("not what the text says", "", 2)
    doc.source._mapped.clear()
    assert doc.source.char_indices(("a", "b")) is None
    assert place(doc, ("a", "b"), 3) == (2, 6)


GUARDISH = [*"abcxyz_.()<>=!,:#&*'\"\\%-+/09 ",
            " ", " ", "  ", "\n", "\n", "\t", "é", "😀", "\u2028", "\x85", "\r"]
# Text of any characters, and guards of words that YAML can write plain over several lines.
GUARD_TEXT = st.one_of(
    st.lists(st.sampled_from(GUARDISH), max_size=40).map("".join),
    st.lists(st.sampled_from(["held(focus.speed", "<", "0.2", "m/s,", "3", "s)", "and", "not",
                              "drone.in_bounds", "x", "", "\n"]),
             min_size=1, max_size=12).map(" ".join))


@settings(max_examples=400, deadline=None)
@given(value=GUARD_TEXT,
       style=st.sampled_from([None, "'", '"', "|", ">"]),
       width=st.integers(min_value=4, max_value=24),
       indent=st.integers(min_value=2, max_value=6),
       unicode=st.booleans(),
       crlf=st.booleans())
def test_char_span_finds_every_character_of_any_dumped_scalar(value, style, width, indent,
                                                              unicode, crlf):
    data = {"phases": {"trail": {"transitions": [{"to": "coarse", "when": value}]}}}
    text = yaml.safe_dump(data, default_style=style, width=width, indent=indent,
                          allow_unicode=unicode)
    if crlf:
        text = text.replace("\n", "\r\n")
    assume(yaml.safe_load(text) == data)
    doc = parse(text)
    assert doc.diagnostics == []
    path = ("phases", "trail", "transitions", 0, "when")
    assert doc.data["phases"]["trail"]["transitions"][0]["when"] == value
    indices = doc.source.char_indices(path)
    assert indices is not None, f"not followed exactly: {text!r}"
    assert len(indices) == len(value)
    assert indices == sorted(set(indices))
    starts = yamlsrc.Lines("m.yaml", text).starts
    node_style = doc.source.scalars[path][1]
    for k, ch in enumerate(value):
        line, col = place(doc, path, k)
        index = starts[line - 1] + col - 1
        assert index == indices[k]
        here = text[index]
        if here == ch:
            continue
        if ch in " \n" and here in "\r\n\x85\u2028\u2029":
            continue  # a folded line break, or an empty line, stands at its break
        assert node_style == '"', (k, ch, here, text)
        assert here == "\\", (k, ch, here, text)
        size = {"x": 4, "u": 6, "U": 10}.get(text[index + 1], 2)
        assert yaml.safe_load('"' + text[index:index + size] + '"') == ch


# -- special files (issue 13, item 6) ---------------------------------------------------------


def _read_in_thread(path, timeout_s=20.0):
    """read_file(path) in a thread, so that a read that blocks fails the test, not the suite."""
    import threading

    box = {}
    thread = threading.Thread(target=lambda: box.setdefault("got", yamlsrc.read_file(path)),
                              daemon=True)
    thread.start()
    thread.join(timeout_s)
    assert not thread.is_alive(), f"reading {path} blocked"
    return box["got"]


def test_a_symlink_to_an_endless_device_reads_only_the_limit_and_says_what_it_is(tmp_path):
    import os

    if not os.path.exists("/dev/zero"):
        return
    link = tmp_path / "zero.yaml"
    link.symlink_to("/dev/zero")  # stat says 0 bytes; it never ends
    text, diags = _read_in_thread(link)
    assert text is None
    assert [d.code for d in diags] == ["E002"]
    assert diags[0].message.startswith(f"{link} is a character device and gave more than")


def test_a_fifo_nobody_writes_is_refused_at_once(tmp_path):
    import os

    fifo = tmp_path / "m.yaml"
    os.mkfifo(fifo)
    text, diags = _read_in_thread(fifo)
    assert text is None
    assert [(d.code, d.message) for d in diags] == [
        ("E001", f"{fifo} is a FIFO and nothing was written to it")]


def test_a_pipe_with_a_mission_in_it_is_read(tmp_path):
    import os

    read_end, write_end = os.pipe()  # what `validate <(cat m.yaml)` hands over
    os.write(write_end, b"a: 1\n")
    os.close(write_end)
    try:
        text, diags = _read_in_thread(f"/dev/fd/{read_end}")
    finally:
        os.close(read_end)
    assert (text, diags) == ("a: 1\n", [])


def test_an_empty_path_is_said_to_be_empty_not_a_directory():
    text, diags = yamlsrc.read_file("")
    assert text is None
    assert [(d.code, d.message) for d in diags] == [("E001", "the path is empty")]


# -- libyaml where it reads as PyYAML does (issue 13, item 7) ---------------------------------

REPO = Path(__file__).resolve().parents[2]
YAML_FILES = sorted([*REPO.glob("missions/*.yaml"), *REPO.glob("tests/missions/*/*.yaml"),
                     *REPO.glob("docs/examples/*.yaml")])


def _shape(node, seen=None):
    """What the builder takes of a node graph: kinds, tags, values, styles and indices."""
    seen = {} if seen is None else seen
    if id(node) in seen:
        return ("alias", seen[id(node)])
    seen[id(node)] = len(seen)
    marks = (node.start_mark.index, node.end_mark.index)
    if isinstance(node, yaml.ScalarNode):
        return ("scalar", node.tag, node.value, node.style or "", marks)
    if isinstance(node, yaml.SequenceNode):
        return ("seq", node.tag, marks, tuple(_shape(v, seen) for v in node.value))
    return ("map", node.tag, marks,
            tuple((_shape(k, seen), _shape(v, seen)) for k, v in node.value))


def _composed(compose, text):
    try:
        return [_shape(n) for n in compose(text)]
    except (yaml.YAMLError, RecursionError, composing.TooDeep) as exc:
        return (type(exc), str(exc))  # _TooDeep's is where the nesting went too deep


def _pyyaml(text):
    return composing._compose_with(composing._PyYAML, text)  # PyYAML's own, with the depth bound


def test_every_mission_of_the_repository_is_composed_as_pyyaml_composes_it():
    for path in YAML_FILES:
        text = path.read_text(encoding="utf-8")
        assert _composed(composing.compose_all, text) == _composed(_pyyaml, text), path


# What libyaml reads otherwise than PyYAML (and so is left to PyYAML), and what it refuses.
DIFFERENT = ["\t", "?", "?x", "[? a]", "\ufeff", "{use: , altitude: 30 ft}", "[a, , b]",
             ">-#", "|#", "key:\n", ": ", "\x00", "\x85", "\u2028", "\r", "- - ", "&a ", "*a",
             "<<: ", "!!str ", "'", '"', "\\", "|\n  x\n", ">-\n", "%YAML 1.1\n---\n", "...\n",
             "\n  ", "# c\n"]


@settings(max_examples=150, deadline=None)
@given(file=st.sampled_from(YAML_FILES),
       edits=st.lists(st.tuples(st.floats(0, 1), st.sampled_from(DIFFERENT),
                                st.integers(0, 6)), min_size=1, max_size=4))
def test_any_text_is_composed_as_pyyaml_composes_it(file, edits):
    text = file.read_text(encoding="utf-8")
    for where, piece, cut in edits:
        at = int(where * len(text))
        text = text[:at] + piece + text[at + cut:]
    assert _composed(composing.compose_all, text) == _composed(_pyyaml, text)


def test_without_libyaml_a_mission_reads_the_same(monkeypatch):
    text = (REPO / "missions" / "alligatr.yaml").read_text(encoding="utf-8")
    fast = parse(text)
    monkeypatch.setattr(composing, "_LIBYAML", None)
    slow = parse(text)
    assert (slow.data, slow.diagnostics) == (fast.data, fast.diagnostics)
    assert slow.source.values == fast.source.values
    assert slow.source.ranges == fast.source.ranges
    assert slow.source.scalars == fast.source.scalars


def test_libyaml_composes_what_it_reads_as_pyyaml_does_and_pyyaml_the_rest(monkeypatch):
    if composing._LIBYAML is None:
        pytest.skip("PyYAML was built without libyaml")
    used = []
    compose = composing._compose_with
    monkeypatch.setattr(composing, "_compose_with",
                        lambda loader, text: used.append(loader) or compose(loader, text))
    parse((REPO / "missions" / "alligatr.yaml").read_text(encoding="utf-8"))
    assert used == [composing._LIBYAML]
    used.clear()
    parse("a: {use: , b: 1}\n")  # an empty value, whose place libyaml puts a column early
    assert used == [composing._LIBYAML, composing._PyYAML]
    used.clear()
    parse("a:\tb\n")  # a tab, which only libyaml takes as a separator
    assert used == [composing._PyYAML]
    used.clear()
    assert parse("a: {b: c?d}\n").diagnostics[0].code == "E004"  # PyYAML's word for it
    assert used == [composing._LIBYAML, composing._PyYAML]
    used.clear()
    parse("description: what if it stops?\n")  # a ? where both read it alike
    assert used == [composing._LIBYAML]
