"""The main job: ``jaxrisk demo`` with the embedded default bundle."""

import json

import cv2
import numpy as np

from jaxrisk.cli import main
from jaxrisk.world.shipped import default_bundle


def test_default_bundle_loads_and_knows_the_demo_objects():
    bundle = default_bundle()
    assert len(bundle.categories) == 338 and bundle.config.max_distance == 0.5
    assert bundle.risk_lut.pair("solo cup", "laptop") == (0.0, "spillage")


def test_demo_writes_images_values_curves_and_ranking(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--frames", "6"]) == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {"values.csv", "ranking.json", "value_curves.png", "risk_rollout_0.png"} <= names
    img = cv2.imread(str(tmp_path / "risk_rollout_0.png"))
    assert img is not None and img.shape[2] == 3 and img.std() > 0
    ranking = json.loads((tmp_path / "ranking.json").read_text())["solo cup"]
    risks = [r["risk"] for r in ranking]
    assert risks == sorted(risks) and all(np.isfinite(risks))
    # the straight path over the laptop is not the safest of the five
    assert ranking[0]["rollout"] != 2
    assert "ranking, safest first" in capsys.readouterr().out
