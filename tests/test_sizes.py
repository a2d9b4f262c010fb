"""What a newcomer can hold in their head at once: no class over 200 lines, no function over 80
lines, no function over 8 parameters (self and cls not counted), in every module of components/
and orchestration/. Read with `ast`, so a module that grows past them fails here, not in review;
the fix is a split by what the pieces hold, not a longer limit."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_CLASS_LINES, MAX_FUNCTION_LINES, MAX_PARAMETERS = 200, 80, 8


def _parameters(f: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = f.args
    n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
    positional = a.posonlyargs + a.args
    return n - (1 if positional and positional[0].arg in ("self", "cls") else 0)


def oversized(source: str) -> list[str]:
    """What in `source` is over a limit, as "name: why"."""
    out = []
    for n in ast.walk(ast.parse(source)):
        lines = (n.end_lineno or n.lineno) - n.lineno + 1 if isinstance(n, ast.stmt) else 0
        if isinstance(n, ast.ClassDef) and lines > MAX_CLASS_LINES:
            out.append(f"class {n.name}: {lines} lines")
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if lines > MAX_FUNCTION_LINES:
                out.append(f"{n.name}: {lines} lines")
            if _parameters(n) > MAX_PARAMETERS:
                out.append(f"{n.name}: {_parameters(n)} parameters")
    return out


def test_the_reader_counts_lines_and_parameters() -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(80))
    src = (f"def long():\n{body}\n\n"
           "def ok(self, a, b, c, d, e, f, g, h):\n    pass\n\n"
           "def wide(a, b, c, d, e, f, g, h, *i):\n    pass\n")
    assert oversized(src) == ["long: 81 lines", "wide: 9 parameters"]
    methods = "\n".join(f"    def m{i}(self):\n        return {i}\n" for i in range(67))
    assert oversized(f"class Big:\n{methods}") == ["class Big: 201 lines"]


def test_no_class_function_or_signature_over_its_limit() -> None:
    found = {str(p.relative_to(ROOT)): bad for pkg in ("components", "orchestration")
             for p in sorted((ROOT / pkg).rglob("*.py")) if (bad := oversized(p.read_text()))}
    assert found == {}
