"""Logging of long work: progress records beside the bars, ``--quiet``, ``--verbose`` and
``--log-json`` (every stderr line a JSON object), restored after each command."""

import json
import logging

import pytest

from jaxrisk.cli import logs
from jaxrisk.writers import progress


@pytest.fixture(autouse=True)
def _every_record(monkeypatch):
    monkeypatch.setattr(progress, "INTERVAL", 0.0)  # a record per item


def _loop(n: int = 3, **kwargs) -> None:
    epochs = progress.bar(range(n), desc="epochs", **kwargs)
    for i in epochs:
        epochs.set_postfix(train_mse=0.5 / (i + 1), val_mse=float("nan"))


def test_json_lines_carry_the_progress_fields_and_nan_as_null(capsys):
    with logs.configured(as_json=True):
        assert not progress.bars_on()  # bars off: the records say it
        _loop()
        logging.getLogger("jaxrisk.jobs").warning("rec_1: FAILED (open): gone")
    lines = capsys.readouterr().err.strip().splitlines()
    docs = [json.loads(line) for line in lines]  # every line is one JSON object
    assert [d["n"] for d in docs[:3]] == [1, 2, 3] and docs[0]["total"] == 3
    assert docs[0]["logger"] == "jaxrisk.progress" and docs[0]["level"] == "info"
    assert docs[2]["train_mse"] == pytest.approx(0.5 / 3) and docs[2]["val_mse"] is None
    assert docs[0]["message"].startswith("epochs: 1/3 (train_mse 0.5")
    assert docs[3]["level"] == "warning" and docs[3]["logger"] == "jaxrisk.jobs"
    assert docs[3]["time"].endswith("Z")
    assert progress.bars_on()  # restored after the command


def test_text_mode_hides_what_a_shown_bar_says_and_prefixes_levels(capsys, monkeypatch):
    with logs.configured():
        _loop(2)  # stderr is not a terminal here: no bar is drawn, the records say it
    err = capsys.readouterr().err
    assert "2/2 [" not in err and err.startswith("epochs: 1/2 (train_mse 0.5")
    monkeypatch.setattr(progress, "_on_terminal", lambda: True)
    with logs.configured():
        _loop()  # the bar is on screen: its records are left out
        logging.getLogger("jaxrisk.cli").info("scoring 2 recordings")
        logging.getLogger("jaxrisk.cli").warning("bfloat16 is emulated")
        logging.getLogger("jaxrisk.cli").debug("not shown")
    err = capsys.readouterr().err
    assert "3/3" in err and "epochs: 1/3" not in err  # the bar, not the records
    assert err.endswith("scoring 2 recordings\nwarning: bfloat16 is emulated\n")
    with logs.configured(verbose=True):
        _loop(2, enabled=False)  # a hidden bar (not a terminal): its records are the progress
        progress.set_bars(False)  # e.g. evaluate --no-progress: the same
        _loop(1)
        logging.getLogger("jaxrisk.cli").debug("shown")
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("epochs: 1/2 (train_mse 0.5") and err[2].startswith("epochs: 1/1")
    assert err[-1] == "debug: shown"


def test_quiet_keeps_warnings_only_and_records_can_be_off(capsys):
    with logs.configured(quiet=True):
        assert not progress.bars_on()
        _loop()
        logging.getLogger("jaxrisk.cli").info("scoring")
        logging.getLogger("jaxrisk.cli").warning("careful")
    assert capsys.readouterr().err == "warning: careful\n"
    with logs.configured(as_json=True):
        _loop(records=False)  # a loop inside one that reports
    assert capsys.readouterr().err == ""
    assert logging.getLogger("jaxrisk").level == logging.NOTSET  # restored


def test_a_command_error_is_one_json_line_and_the_options_go_anywhere(tmp_path, capsys):
    from jaxrisk.cli import main, parser

    missing = str(tmp_path / "none.npz")
    assert main(["score", "--input", missing, "--out", str(tmp_path / "o"), "--log-json"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    doc = json.loads(lines[0])
    assert doc["level"] == "error" and doc["message"] == f"no input {missing!r}"
    assert main(["-q", "score", "--input", missing, "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == f"error: no input {missing!r}\n"  # errors stay
    p = parser()
    assert p.parse_args(["--quiet", "bundle", "info", "B"]).quiet  # before the command
    assert p.parse_args(["bundle", "info", "B", "--log-json"]).log_json  # or after it
    with pytest.raises(SystemExit):
        p.parse_args(["score", "--quiet", "--verbose", "--input", "x", "--out", "o"])


ESCAPES = "\x1b]0;owned\x07\x1b[2J"  # set the terminal's title, clear its screen


def test_user_strings_reach_the_terminal_with_control_characters_spelled_out(tmp_path, capsys):
    from jaxrisk.cli import main

    ratings = tmp_path / "r.csv"
    ratings.write_text(
        f"object_a,object_b,rating_1_unsafe_5_safe,reason\nknife,{ESCAPES}laptop,1,cut\n"
    )
    assert main(["prior", "show", "--held", "knife", "--ratings", str(ratings)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out
    assert "\\x1b]0;owned\\x07\\x1b[2jlaptop" in out  # shown as what it is (lower case)
    assert main(["prior", "show", "--held", f"{ESCAPES}knife"]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and err.startswith("error:") and err.count("\n") == 1
    with logs.configured():
        logs.log().warning(f"category {ESCAPES}x\nnext line")
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\\x1b]0;owned" in err and "\nnext line" in err


def test_a_closed_pipe_ends_the_output_quietly(tmp_path):
    """``jaxrisk prior show | head -1``: no "Broken pipe" error, no traceback."""
    import subprocess
    import sys

    code = "from jaxrisk.cli import entry; entry()"
    run = subprocess.run(
        f"{sys.executable} -c '{code}' prior show --held knife | head -1",
        shell=True, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.stdout.startswith("held 'knife'") and run.stdout.count("\n") == 1
    assert "Broken pipe" not in run.stderr and "Traceback" not in run.stderr, run.stderr


def test_log_json_leaves_no_plain_line(tmp_path, capsys, monkeypatch):
    """Under --log-json every line on stderr is a JSON record: a usage error, a bug's
    traceback, an interrupt, the compilation cache's warning."""
    import jaxrisk.cli as cli
    from jaxrisk.cli import compile_cache, interrupts

    def records() -> list[dict]:
        return [json.loads(line) for line in capsys.readouterr().err.strip().splitlines()]

    with pytest.raises(SystemExit):
        cli.main(["--log-json", "plan", "--samples", "many"])
    (doc,) = records()
    assert doc["level"] == "error" and "--samples" in doc["message"]

    def bug(args):
        raise RuntimeError("a bug")

    real = cli.parser

    def every_command_a_bug(p):
        for action in p._actions:
            choices = getattr(action, "choices", None)
            for sub in choices.values() if isinstance(choices, dict) else ():
                if hasattr(sub, "_actions"):
                    sub.set_defaults(func=bug)
                    every_command_a_bug(sub)
        return p

    def buggy():
        return every_command_a_bug(real())

    monkeypatch.setattr(cli, "parser", buggy)
    assert cli.main(["bundle", "info", "B", "--log-json"]) == 1
    (doc,) = records()
    assert doc["level"] == "critical" and "RuntimeError: a bug" in doc["message"]
    assert "Traceback" in doc["traceback"]
    with pytest.raises(RuntimeError, match="a bug"):  # in text mode a bug is its traceback
        cli.main(["bundle", "info", "B"])
    logs.set_command_line(["--log-json"])
    compile_cache.enable({compile_cache.ENV: "/proc/forbidden"})
    (doc,) = records()
    assert doc["level"] == "warning" and "cannot write a cache" in doc["message"]
    interrupts._interrupted(fresh_line=True)
    (doc,) = records()
    assert doc["level"] == "error" and doc["message"] == "interrupted"
    logs.set_command_line([])


def test_quiet_and_verbose_are_refused_together_on_either_side(capsys):
    from jaxrisk.cli import main

    for argv in (["--quiet", "bundle", "info", "B", "--verbose"],
                 ["-v", "bundle", "info", "B", "-q"]):  # fmt: skip
        with pytest.raises(SystemExit) as code:
            main(argv)
        assert code.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "not allowed with argument --quiet" in err[0]
