"""bench.funclen: no function of codec, encoder or decoder over 80 lines."""

import pytest
from bench import funclen


@pytest.mark.slow
def test_no_function_of_the_products_is_over_the_limit():
    bad = funclen.too_long(funclen.functions())
    assert not bad, "\n".join(f"{f.path}:{f.line}: {f.name} {f.lines} lines" for f in bad)


def test_methods_and_nested_functions_are_counted_with_their_names(tmp_path):
    (tmp_path / "codec").mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(85))
    (tmp_path / "codec" / "a.py").write_text(f"class A:\n    def m(self):\n{body.replace('    ', '        ')}\n\n"
                                             f"def f():\n    def g():\n        pass\n    return g\n",
                                             encoding="utf-8")
    found = funclen.functions(tmp_path, ("codec",))
    assert [(f.name, f.lines) for f in found] == [("A.m", 86), ("f", 4), ("f.g", 2)]
    assert [f.name for f in funclen.too_long(found)] == ["A.m"]
