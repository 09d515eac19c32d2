from alligatr.mission import yamlsrc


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
    assert doc.diagnostics[0].code in ("E004", "E005")
