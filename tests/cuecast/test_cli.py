"""cuecast.cli.main: the error boundary, and a side's missing packages named with the extra to install."""

import pytest

from cuecast import cli


def _only(monkeypatch, **command):
    c = cli.Command(name="frob", help="frob", add_arguments=lambda p: None, **command)
    monkeypatch.setattr(cli, "discover", lambda: [c])


def _missing(name):
    def run(args):
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    return run


@pytest.mark.parametrize("side, extra, wanted", [("encoder", "", "cuecast[encoder]"),
                                                 ("decoder", "", "cuecast[decoder]"),
                                                 ("any", "", "cuecast[lab]"),
                                                 ("encoder", "batch", "cuecast[batch]")])
def test_a_missing_package_names_the_extra_to_install(monkeypatch, capsys, side, extra, wanted):
    _only(monkeypatch, run=_missing("phonemizer"), side=side, extra=extra)
    assert cli.main(["frob"]) == 2
    err = capsys.readouterr().err
    assert "'phonemizer'" in err and f"pip install '{wanted}'" in err and "internal error" not in err


def test_a_missing_module_of_cuecast_itself_is_a_bug_not_an_extra(monkeypatch, capsys):
    _only(monkeypatch, run=_missing("codec.nothing"))
    assert cli.main(["frob"]) == 70
    assert "internal error" in capsys.readouterr().err
