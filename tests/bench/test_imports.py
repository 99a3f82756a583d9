"""bench.imports: the import graph's rules, checked on the tree and on made-up trees."""

import pytest
from bench import imports


def _tree(tmp_path, files):
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return tmp_path


@pytest.mark.slow
def test_the_tree_keeps_the_rules():
    bad = imports.violations(imports.edges())
    assert not bad, "\n".join(f"{e.module}:{e.line}: {e.imported}" for e in bad)


def test_encoder_importing_decoder_inside_a_function_is_a_violation(tmp_path):
    root = _tree(tmp_path, {"encoder/a.py": "def f():\n    from decoder.render import x\n",
                            "decoder/b.py": "from ..codec import score\n"})
    bad = imports.violations(imports.edges(root))
    assert [(e.module, e.target) for e in bad] == [("encoder/a.py", "decoder")]


def test_lab_is_for_bench_tests_and_the_lab_commands(tmp_path):
    root = _tree(tmp_path, {"decoder/a.py": "import lab.cuer\n",
                            "bench/b.py": "import lab.cuer\n",
                            "cuecast/commands/models.py": "from lab import cuer\n",
                            "cuecast/commands/decode.py": "from lab import cuer\n"})
    bad = imports.violations(imports.edges(root))
    assert sorted(e.module for e in bad) == ["cuecast/commands/decode.py", "decoder/a.py"]


def test_the_test_material_in_cuecast_counts_as_the_lab(tmp_path):
    root = _tree(tmp_path, {"encoder/a.py": "from cuecast.material import voices\n",
                            "cuecast/commands/encode.py": "import cuecast.material.programmes\n",
                            "cuecast/material/voices.py": "from lab.cuer import corpus\nimport encoder.vad\n",
                            "cuecast/demo.py": "from cuecast.material import programmes\n",
                            "lab/x.py": "from cuecast.material.voices import Source\n"})
    bad = imports.violations(imports.edges(root))
    assert sorted((e.module, e.target) for e in bad) == [("cuecast/commands/encode.py", "lab"), ("encoder/a.py", "lab")]
