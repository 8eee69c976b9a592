"""The command line, run in-process on tiny inputs."""

import json

from jaxrisk.cli import main
from jaxrisk.storage.shipped import categories


def test_categories_shipped():
    names = categories()
    assert len(names) == 338 and "solo cup" in names and "laptop" in names


def test_example_writes_values_and_ranking(tmp_path, capsys):
    assert main(["example", "--out", str(tmp_path), "--b", "3", "--t", "2", "--size", "32x48"]) == 0
    lines = (tmp_path / "values.csv").read_text().splitlines()
    assert lines[0] == "rollout,frame,held,risk,valid" and len(lines) == 1 + 3 * 2
    ranking = json.loads((tmp_path / "ranking.json").read_text())
    risks = [r["risk"] for r in ranking["solo cup"]]
    assert sorted(risks) == risks and sorted(r["rollout"] for r in ranking["solo cup"]) == [0, 1, 2]
    assert "best rollout" in capsys.readouterr().out


def test_bad_held_name_is_a_clean_error(tmp_path, capsys):
    assert main(["example", "--out", str(tmp_path), "--held", "lapptop", "--size", "32x48"]) == 2
    assert "close matches: ['laptop'" in capsys.readouterr().err
