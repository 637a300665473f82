"""The sizes the code is kept to: no source file over 600 lines, no function over 80 lines (the
Python package parsed by ``ast``; the C++ core scanned brace by brace, comments and strings left
out). The binding lists of ``bindings/`` are declarative and not held to the function rule."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 80

#: A C++ block's header (the text since the last ';', '{' or '}') that opens a scope, not a body.
_SCOPE = re.compile(r"^(template\s*<.*>\s*)?(namespace|class|struct|enum|union|extern)\b", re.S)
#: ... that opens a function's body: a parameter list, then qualifiers or a trailing return type;
#: or a constructor's initializer list.
_SIGNATURE = re.compile(
    r"\)\s*(const\s*)?(noexcept\s*)?(override\s*)?(final\s*)?(->\s*[\w:<>,\s*&]+)?$"
)
_INITIALIZERS = re.compile(r"\)\s*(noexcept\s*)?:\s*[\w:]+\s*[({].*$", re.S)
_CONTROL = re.compile(r"^(if|for|while|switch|catch|do|else|try)\b")


def _without_comments_and_strings(text: str) -> str:
    """The text with comments, string and character literals blanked (newlines kept)."""
    pattern = re.compile(r'//[^\n]*|/\*.*?\*/|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'', re.S)
    return pattern.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)


def cpp_function_lengths(text: str) -> list[tuple[int, int]]:
    """(first line, lines) of each function body outside any other function, from its opening
    brace to its closing one."""
    code = _without_comments_and_strings(text)
    stack: list[tuple[str, int]] = []  # (kind, line of the opening brace)
    boundary, line, found = 0, 1, []
    for at, ch in enumerate(code):
        if ch == "\n":
            line += 1
        elif ch == "{":
            header = " ".join(code[boundary:at].split())
            if any(kind == "function" for kind, _ in stack):
                kind = "block"
            elif _SCOPE.match(header):
                kind = "scope"
            elif _CONTROL.match(header):
                kind = "block"
            elif header.endswith("=") or (
                not _SIGNATURE.search(header) and re.search(r"[\w>]$", header)
            ):
                kind = "init"  # an aggregate or a braced initializer: `x = {`, `m_y{`
            elif _SIGNATURE.search(header) or _INITIALIZERS.search(header):
                kind = "function"
            else:
                kind = "block"
            stack.append((kind, line))
            if kind != "init":
                boundary = at + 1
        elif ch == "}":
            kind, start = stack.pop()
            if kind == "function":
                found.append((start, line - start + 1))
            if kind != "init":
                boundary = at + 1
        elif ch == ";":
            boundary = at + 1
    return found


def python_function_lengths(text: str) -> list[tuple[str, int]]:
    """(name, lines) of each function, its decorators and docstring included."""
    out = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            out.append((node.name, node.end_lineno - first + 1))
    return out


def _sources(*patterns: str) -> list[Path]:
    return sorted(p for pattern in patterns for p in ROOT.glob(pattern))


def test_no_source_file_is_over_600_lines():
    files = _sources("python/vmserv/**/*.py", "cpp/**/*.[ch]pp", "bindings/**/*.[ch]pp")
    assert len(files) > 100
    long = {
        str(p.relative_to(ROOT)): n
        for p in files
        if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES
    }
    assert not long, f"over {MAX_FILE_LINES} lines: {long}"


def test_no_python_function_is_over_80_lines():
    long = {}
    for p in _sources("python/vmserv/**/*.py"):
        for name, n in python_function_lengths(p.read_text()):
            if n > MAX_FUNCTION_LINES:
                long[f"{p.relative_to(ROOT)}:{name}"] = n
    assert not long, f"over {MAX_FUNCTION_LINES} lines: {long}"


def test_no_cpp_function_is_over_80_lines():
    files = _sources("cpp/**/*.[ch]pp")
    counted = 0
    long = {}
    for p in files:
        for start, n in cpp_function_lengths(p.read_text()):
            counted += 1
            if n > MAX_FUNCTION_LINES:
                long[f"{p.relative_to(ROOT)}:{start}"] = n
    assert counted > 300  # the scanner sees the core's functions
    assert not long, f"over {MAX_FUNCTION_LINES} lines: {long}"


LONG_CPP = """
namespace vmserv {
namespace {
// a comment with a brace {
struct Box { int a = 0; };
double small(double x) { return x; }
}  // namespace
Foo::Foo(int x) : m_x(x), m_y{0} {
  if (x) { call(); }
}
double Foo::big(const std::vector<int> &v) const {
%s
  auto f = [&](int k) { return k; };
  return 0.0;
}
}  // namespace vmserv
"""


@pytest.mark.parametrize("body_lines, expected", [(3, 7), (90, 94)])
def test_the_cpp_scanner_measures_each_function(body_lines, expected):
    text = LONG_CPP % "\n".join(f'  x += "{{" + {k};' for k in range(body_lines))
    lengths = cpp_function_lengths(text)
    assert [n for _, n in lengths] == [1, 3, expected]
