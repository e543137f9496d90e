"""tools/mutation.py: its mutants are one small valid change each, drawn repeatably, and its
named bugs (issue 41) still apply to today's modules."""
from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("mutation", REPO / "tools" / "mutation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_named_bugs_apply_once_each():
    M = _tool()
    for module, old, new, what, tests in M.NAMED:
        src = (REPO / M.PKG / module).read_text()
        assert src.count(old) == 1, f"{module}: the text of '{what}' moved; update NAMED in tools/mutation.py"
        ast.parse(src.replace(old, new))
        assert all((REPO / t).is_file() for t in tests), tests
    assert all((REPO / t).is_file() for tests in M.MODULES.values() for t in tests)


def test_a_mutant_is_one_small_change():
    M = _tool()
    src = '''"""doc 1 + 2"""
def f(a, b: int = 3):
    """x < y"""
    if a < b and not a:
        raise ValueError(f"bad {a + 1}")
    return min(a * 2, -b)
'''
    found = [(info["kind"], info["before"], info["after"]) for info in (M.mutant(src, k)[1]
             for k in range(len(M.sites(ast.parse(src)))))]
    # the docstrings and the error message are never mutated
    assert sorted(found) == sorted([("number", "3", "4"), ("boolean", "a < b and not a", "a < b or not a"),
                                    ("name", "min", "max"), ("comparison", "a < b", "a <= b"),
                                    ("unary", "not a", "a"), ("operator", "a * 2", "a / 2"),
                                    ("unary", "-b", "b"), ("number", "2", "3")])
    for k in range(len(found)):                  # valid Python, and not the original
        text, _ = M.mutant(src, k)
        assert ast.dump(ast.parse(text)) != ast.dump(ast.parse(src))
