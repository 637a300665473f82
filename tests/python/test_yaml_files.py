"""The one YAML loader (vmserv.yaml_files): aliases refused, sizes and depths bounded, YAML 1.2's
numbers; the truth is the YAML 1.2 core schema's table and PyYAML's own reading where the two
agree."""

from __future__ import annotations

import math

import pytest
import yaml
from hostile_files import ALIAS_CHAIN
from isolated import run_ok

from vmserv.yaml_files import MAX_YAML_DEPTH, load_yaml, parse_yaml


def test_yaml_1_2_numbers_are_numbers():
    doc = parse_yaml(
        "a: 1e-6\nb: -2E+5\nc: 1e300\nd: .5\ne: 5.\nf: 0x1F\ng: 0o17\nh: 12\ni: +3\n"
        "j: .inf\nk: -.Inf\nl: .nan\nm: '1e-6'\nn: 1_000\no: 2001-12-14\np: yes\nq: true\n"
        "r: ~\ns:\nt: !!float 3\n"
    )
    assert doc["a"] == 1e-6 and doc["b"] == -2e5 and doc["c"] == 1e300
    assert (doc["d"], doc["e"], doc["f"], doc["g"], doc["h"], doc["i"]) == (0.5, 5.0, 31, 15, 12, 3)
    assert doc["j"] == math.inf and doc["k"] == -math.inf and math.isnan(doc["l"])
    assert isinstance(doc["h"], int) and isinstance(doc["t"], float) and doc["t"] == 3.0
    # strings in YAML 1.2's core schema (PyYAML's 1.1 reads some of them otherwise)
    assert (doc["m"], doc["n"], doc["o"], doc["p"]) == ("1e-6", "1_000", "2001-12-14", "yes")
    assert doc["q"] is True and doc["r"] is None and doc["s"] is None
    # where the two schemas agree, the same document as PyYAML's
    same = "x: [1, 2.5, -3.0e-2, true, null, text, 'q']\ny: {z: 1.0e+3}\n"
    assert parse_yaml(same) == yaml.safe_load(same)
    assert yaml.safe_load("a: 1e-6")["a"] == "1e-6"  # what YAML 1.1 made of it


def test_an_alias_chain_is_refused_where_it_appears():
    text = ALIAS_CHAIN + "data: *a8\n"
    with pytest.raises(ValueError, match=r"cal\.yaml: line 2: a YAML alias \(\*a0\)"):
        parse_yaml(text, "cal.yaml")
    with pytest.raises(ValueError, match="a YAML alias"):
        parse_yaml("a: &x 1\nb: *x\n")


@pytest.mark.slow
def test_deep_nesting_is_refused_without_recursion():
    # libyaml's own composer recurses in C and kills the process on this: a child interpreter
    out = run_ok(
        """
        from vmserv.yaml_files import parse_yaml
        for text in ("[" * 100000, "a:\\n" + "".join(" " * i + "b:\\n" for i in range(1, 5000))):
            try:
                parse_yaml(text, "deep.yaml")
            except ValueError as exc:
                print(exc)
        """,
        timeout=60,
    )
    lines = out.strip().splitlines()
    # (libyaml's scanner may refuse a flow nesting of 1000 itself, before the first event)
    assert len(lines) == 2 and all(x.startswith("deep.yaml: ") for x in lines), lines
    assert "nesting depth" in lines[0] or f"nested deeper than {MAX_YAML_DEPTH}" in lines[0]
    assert f"line 65: nested deeper than {MAX_YAML_DEPTH}" in lines[1]
    assert parse_yaml("[" * MAX_YAML_DEPTH + "]" * MAX_YAML_DEPTH) is not None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a: 1\na: 2\n", "the key 'a' given twice"),
        ("a: 1\n---\nb: 2\n", "a second document"),
        ("a: !!python/object:os.system ls\n", "the tag tag:yaml.org,2002:python/object"),
        ("? [1]\n: 2\n", "a list or mapping as a key"),
        ("a: [\n", "not valid YAML"),
        ("a: " + "9" * 1001 + "\n", "an integer of 1001 digits"),
    ],
)
def test_what_is_not_read_is_named(text, message):
    with pytest.raises(ValueError, match=r"^f\.yaml: ") as info:
        parse_yaml(text, "f.yaml")
    assert message in str(info.value)


def test_files_beyond_the_size_cap_or_not_utf8_are_refused(tmp_path, monkeypatch):
    import vmserv.yaml_files as yf

    f = tmp_path / "big.yaml"
    f.write_text("a: [" + ", ".join(["1"] * 1000) + "]\n")
    assert len(load_yaml(f)["a"]) == 1000
    monkeypatch.setattr(yf, "MAX_YAML_BYTES", 1000)
    with pytest.raises(ValueError, match=rf"{f}: \d+ bytes, larger than"):
        load_yaml(f)
    g = tmp_path / "latin1.yaml"
    g.write_bytes(b"a: caf\xe9\n")
    with pytest.raises(ValueError, match=rf"{g}: not UTF-8 text"):
        load_yaml(g)


def test_a_bounded_list_is_refused_at_its_first_entry_too_many():
    text = (
        "a:\n  poses:\n" + "".join(f"    - [{i}, 0]\n" for i in range(6)) + "  other: [1, 2, 3]\n"
    )
    limits = {"a.poses": 5}
    with pytest.raises(
        ValueError, match=r"^s\.yaml: a\.poses: more than 5 entries \(entry 6 at line 8\)"
    ):
        parse_yaml(text, "s.yaml", list_limits=limits)
    # up to the limit, the document as without one; other fields and nested lists not bounded
    assert parse_yaml(text, list_limits={"a.poses": 6}) == parse_yaml(text)
    assert parse_yaml(text, list_limits={"a.other": 3})["a"]["other"] == [1, 2, 3]
    assert parse_yaml(text, list_limits={"a.poses[0]": 2})["a"]["poses"][0] == [0, 0]
    with pytest.raises(ValueError, match=r"a\.poses\[2\]: more than 1 entries"):
        parse_yaml(text, list_limits={"a.poses[2]": 1})
    with pytest.raises(ValueError, match=r"^x: more than 2 entries"):
        parse_yaml("x: [1, 2, 3]\n", "", list_limits={"x": 2})
