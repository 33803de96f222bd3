"""Every verb module under chisel_cli/verb is a ``chisel`` verb whose ``--help`` works."""

import pkgutil

import pytest

from chisel_cli import cli, verb
from chisel_cli.cli import main

# A verb's name is its module's, with a dash for an underscore (netft_sim: netft-sim).
MODULES = sorted(m.name.replace('_', '-') for m in pkgutil.iter_modules(verb.__path__))


def test_every_verb_module_is_registered():
    assert MODULES, 'no verb modules found'
    assert sorted(cli.verb_name(m) for m in cli.VERBS) == MODULES


@pytest.mark.parametrize('name', MODULES)
def test_verb_help_works(name, capsys):
    with pytest.raises(SystemExit) as info:
        main([name, '--help'])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f'usage: chisel {name}')


def test_top_level_help_lists_every_verb(capsys):
    with pytest.raises(SystemExit) as info:
        main(['--help'])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in MODULES:
        assert f'\n    {name} ' in out
