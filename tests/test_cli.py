"""The ``b2f`` dispatcher."""

from contracts.commands import entry_point
from toolkit import cli


def test_help_lists_every_command(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out


def test_unknown_command_is_an_error(capsys):
    assert cli.main(["no-such-command"]) == 2
    assert "unknown command" in capsys.readouterr().err


def test_no_arguments_prints_usage_and_fails(capsys):
    assert cli.main([]) == 2
    assert "usage" in capsys.readouterr().out


def test_every_command_module_has_main():
    # an entry is "module" (its main) or "module:function" (contracts.commands)
    for name, (entry, _) in cli.COMMANDS.items():
        assert callable(entry_point(entry)), name
