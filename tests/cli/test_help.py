"""Command-line help a user can work from, and errors that end in one line."""

import argparse

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, given, settings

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


def test_train_help_names_the_command(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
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
    assert exit_info.value.code == 2  # argparse's errors too: one line, no usage block
    assert capsys.readouterr().err.strip().splitlines() == [
        "error: jaxrisk score: argument --chunk: expected an integer ≥ 1, got 'x' "
        "(see 'jaxrisk score --help')"
    ]


def _leaf_commands():
    """``(argv prefix, parser)`` of every command that runs (bundle info, prior build, ...)."""
    out, todo = [], [([], parser())]
    while todo:
        prefix, p = todo.pop()
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out.append((prefix, p))
        for sub in subs:
            todo += [([*prefix, name], child) for name, child in sub.choices.items()]
    return sorted(out, key=lambda c: c[0])


LEAVES = _leaf_commands()


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    which=st.integers(0, len(LEAVES) - 1),
    mistake=st.sampled_from(["unknown option", "bad value", "missing value", "nothing"]),
    word=st.text("abcxyz-", min_size=1, max_size=8),
)
def test_every_usage_error_of_every_command_is_one_line(capsys, which, mistake, word):
    """A usage error — an option that does not exist, a value of the wrong kind, an option
    without its value, no arguments at all — ends in one ``error:`` line and exit code 2 for
    every command, never argparse's usage block or a traceback."""
    prefix, command = LEAVES[which]
    valued = [a for a in command._actions if a.option_strings and a.nargs != 0 and a.type]
    if mistake == "unknown option":
        argv = [*prefix, f"--no-such-{word}"]
    elif mistake == "bad value" and valued:
        argv = [*prefix, valued[0].option_strings[0], f"{word}!"]
    elif mistake == "missing value" and valued:
        argv = [*prefix, valued[-1].option_strings[0]]
    else:
        argv = prefix
        if not any(a.required for a in command._actions) and not command._get_positional_actions():
            return  # a command that runs without arguments (demo) is no usage error
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: jaxrisk"), (argv, captured.err)
    assert "usage:" not in captured.err and "Traceback" not in captured.err


@pytest.mark.parametrize(
    "argv", [["--recordings", "0"], ["--recordings", "-3"], ["--seed", "-1"], ["--target", "x"]]
)
def test_build_default_refuses_bad_numbers_before_any_work(argv, tmp_path, capsys):
    out = tmp_path / "bundle"
    with pytest.raises(SystemExit) as exit:
        main(["build-default", *argv, "--out", str(out)])
    assert exit.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: jaxrisk build-default: argument")
    assert not out.exists()


def _every_command(p, path=()):
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _every_command(sub, (*path, name))
    yield path, p


def test_every_command_shows_examples_that_parse_and_every_default():
    import shlex

    from jaxrisk.cli import parser

    root = parser()
    for path, p in _every_command(root):
        text = p.format_help()
        assert "examples:" in text, f"jaxrisk {' '.join(path)} --help has no examples"
        examples = text.split("examples:", 1)[1].replace("\\\n", " ")
        for line in examples.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("jaxrisk ") and "..." not in line and "*" not in line:
                root.parse_args(shlex.split(line)[1:])  # SystemExit: the example is wrong
        for action in p._actions:
            if action.option_strings and not action.required and action.nargs != 0:
                if action.dest != "help" and not isinstance(action, argparse._SubParsersAction):
                    shown = p._get_formatter()._get_help_string(action)
                    assert "default" in shown, f"jaxrisk {' '.join(path)} {action.option_strings}"
