"""Command-line help a user can work from, and errors that end in one line."""

import argparse

import pytest

from jaxrisk.cli import main, parser
from jaxrisk.cli.help import one_line


def _commands():
    p = parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return p, sub.choices


def test_every_command_and_option_is_described(capsys):
    p, commands = _commands()
    assert set(commands) >= {"demo", "example", "score", "plan", "train", "build-default", "bundle"}
    top = p.format_help()
    assert "examples:" in top and "``" not in top
    for name, command in commands.items():
        text = command.format_help()
        assert command.description, name
        assert "``" not in text, name
        for action in command._actions:
            if (
                action.option_strings
                and action.dest != "help"
                and not isinstance(action, argparse._SubParsersAction)
            ):
                assert action.help, f"{name} {action.option_strings} has no help"
    assert "(default: 16)" in commands["score"].format_help()
    assert "(default: 50)" in commands["train"].format_help()


def test_standalone_train_help_names_the_command(capsys):
    from jaxrisk.train.run import main as train_main

    with pytest.raises(SystemExit):
        train_main(["--help"])
    assert capsys.readouterr().out.startswith("usage: jaxrisk train")


def test_errors_are_one_line(tmp_path, capsys):
    assert one_line(OSError("a\nb  c")) == "error: a b c"
    assert (
        main(
            [
                "plan",
                "--input",
                str(tmp_path / "no.npz"),
                "--start",
                "0",
                "0",
                "1",
                "--goal",
                "1",
                "0",
                "1",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error:")
    with pytest.raises(SystemExit) as exit_info:
        main(["score", "--chunk", "x", "--input", "a", "--out", "b"])
    assert exit_info.value.code == 2  # argparse: usage and one error line
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("jaxrisk score: error:")
