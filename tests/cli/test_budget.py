"""``--memory-budget`` on every command: shown in --help, a count over it refused in one
``error:`` line before any work (the input is not even read), nothing written."""

import pytest

from jaxrisk.cli import main

PLAN = ["plan", "--input", "missing.npz", "--start", "0", "0", "0.6", "--goal", "0.3", "0",
        "0.6"]  # fmt: skip


@pytest.mark.parametrize(
    "extra, said",
    [
        (["--planner", "corridor", "--dt", "1e-7"], "curve samples"),
        (["--planner", "corridor", "--pieces", "100000"], "Bézier pieces"),
        (["--planner", "corridor", "--speed", "1e-9"], "curve samples"),
        (["--horizon", "200000"], "horizon 200,000"),
        (["--samples", "20000000"], "samples 20,000,000"),
        (["--planner", "gradient", "--samples", "2000000000"], "restarts"),
    ],
)
def test_plan_counts_over_the_budget_end_in_one_error_line(extra, said, tmp_path, capsys):
    out = tmp_path / "plan"
    assert main([*PLAN, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and said in err[0], err
    assert "memory budget of 4 GiB" in err[0]
    assert not out.exists()


def test_the_budget_is_an_option_of_every_command_before_or_after_its_name(tmp_path, capsys):
    out = tmp_path / "plan"
    extra = ["--samples", "2000000", "--horizon", "16"]  # ~9 GiB
    for argv in (["--memory-budget", "1GiB", *PLAN], [*PLAN, "--memory-budget", "1GiB"]):
        assert main([*argv, "--out", str(out), *extra]) == 2
        assert "memory budget of 1 GiB" in capsys.readouterr().err
    # raised past the estimate, the counts pass and the next problem is the missing input
    assert main([*PLAN, "--memory-budget", "64GiB", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert "missing.npz" in err and "budget" not in err
    with pytest.raises(SystemExit) as code:  # argparse's own: one error line, exit code 2
        main([*PLAN, "--memory-budget", "lots", "--out", str(out)])
    assert code.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "size such as 4GiB" in err[0]
    for command in (["plan"], ["score"], ["batch"], ["demo"], []):
        with pytest.raises(SystemExit):
            main([*command, "--help"])
        shown = capsys.readouterr().out
        assert "--memory-budget" in shown and "4 GiB" in shown, command


@pytest.mark.parametrize(
    "argv, said",
    [
        (["demo", "--frames", "100000000"], "--frames 100000000 × 7 rollouts"),
        (["example", "--b", "100000", "--t", "100"], "--b 100000 × --t 100"),
        (["example", "--size", "100000x100000"], "frames of 100,000×100,000"),
    ],
)
def test_generated_frames_over_the_budget_end_in_one_error_line(argv, said, tmp_path, capsys):
    out = tmp_path / "o"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0] and "memory budget" in err[0], err
    assert not out.exists()
