"""The main job: ``jaxrisk demo`` with the embedded default bundle."""

import json

import cv2
import numpy as np
import pytest

from jaxrisk.cli import main
from jaxrisk.storage.shipped import default_bundle


@pytest.mark.slow
def test_default_bundle_loads_and_knows_the_demo_objects():
    bundle = default_bundle()
    assert len(bundle.categories) == 338 and bundle.config.max_distance == 0.5
    p_safe, reason = bundle.risk_lut.pair("solo cup", "laptop")
    assert p_safe <= 0.25 and reason == "spillage"  # the graded 1, calibrated or not


@pytest.mark.slow
def test_demo_writes_images_values_curves_and_ranking(tmp_path, capsys):
    rrd = str(tmp_path) + ".rrd"
    assert main(["demo", "--out", str(tmp_path), "--frames", "6", "--rerun", rrd]) == 0
    _check_rerun(rrd, tmp_path)
    names = {p.name for p in tmp_path.iterdir()}
    assert {"values.csv", "ranking.json", "value_curves.png", "risk_rollout_0.png"} <= names
    assert {"plan.png", "risk_rollout_5.png", "frame_pictures.png"} <= names
    assert {"corridor.png", "risk_rollout_6.png"} <= names
    img = cv2.imread(str(tmp_path / "risk_rollout_0.png"))
    assert img is not None and img.shape[2] == 3 and img.std() > 0
    # the colour bar at the right: turbo from red (1, risky, top) to dark blue (0, bottom)
    bar = img[40 : img.shape[0] - 60, -88:-74].astype(int)  # BGR
    assert bar[0].mean(0)[2] > bar[0].mean(0)[0] and bar[-1].mean(0)[0] > bar[-1].mean(0)[2]
    panel = cv2.imread(str(tmp_path / "frame_pictures.png"))
    assert panel.shape[0] >= 480 and panel.std() > 0
    doc = json.loads((tmp_path / "ranking.json").read_text())
    ranking = doc["solo cup"]
    risks = [r["risk"] for r in ranking]
    assert risks == sorted(risks) and all(np.isfinite(risks)) and len(ranking) == 7
    # the straight path over the laptop is not the safest
    assert ranking[0]["rollout"] != 2 and "straight" in ranking_entry(ranking, 2)["label"]
    # the planning scene: MPPI beats the straight line on the map and, rendered and
    # scored like the other rollouts, by the scorer too
    planning = doc["planning"]
    assert planning["planner"] == "MPPI" and planning["plan_rollout"] == 5
    assert planning["plan"]["map_risk"] < planning["straight_line"]["map_risk"]
    assert planning["plan"]["goal_miss"] < 0.01
    assert ranking_entry(ranking, 5)["risk"] < ranking_entry(ranking, 2)["risk"]
    assert ranking_entry(ranking, 5)["label"].endswith("(MPPI plan)")
    # the paper's planner on the same map: certified outside the α-balls, and ranked
    # safer than the straight line by the scorer
    corridor = planning["corridor"]
    assert corridor["certified"] and corridor["clearance_bound_m"] >= 0
    assert corridor["rollout"] == 6 and corridor["pieces"] == 16
    assert ranking_entry(ranking, 6)["risk"] < ranking_entry(ranking, 2)["risk"]
    assert ranking_entry(ranking, 6)["label"].endswith("(corridor plan)")
    section = cv2.imread(str(tmp_path / "corridor.png"))
    assert section is not None and section.shape[1] > 600 and section.std() > 0
    plan = cv2.imread(str(tmp_path / "plan.png"))
    assert plan is not None and plan.shape[1] > 400 and plan.std() > 0
    assert "ranking, safest first" in capsys.readouterr().out


def ranking_entry(ranking: list[dict], rollout: int) -> dict:
    return next(r for r in ranking if r["rollout"] == rollout)


def _check_rerun(rrd: str, out) -> None:
    """The demo's Rerun recording, read back with Rerun's own reader: every rollout's frame
    values and trajectory value as values.csv and ranking.json give them, its images with
    their annotation contexts, the map and the paths."""
    import csv

    from jaxrisk.readers.rerun_file import read_rrd
    from jaxrisk.writers.rerun_log import REASON_OFFSET

    got = read_rrd(rrd)
    with open(out / "values.csv") as f:
        rows = list(csv.DictReader(f))
    ranking = json.loads((out / "ranking.json").read_text())["solo cup"]
    for i in range(7):
        values = got[f"/rollout_{i}/values/solo_cup"]
        assert [r["frame"] for r in values] == list(range(6))
        want = [float(r["risk"]) for r in rows if r["rollout"] == str(i)]
        np.testing.assert_allclose([r["Scalars:scalars"][0] for r in values], want, atol=1e-6)
        traj = got[f"/rollout_{i}/trajectory/solo_cup"][0]["Scalars:scalars"][0]
        assert traj == pytest.approx(ranking_entry(ranking, i)["risk"], abs=1e-6)
        for entity in ("camera", "camera/rgb", "camera/depth", "camera/risk/solo_cup",
                       "camera/reason/solo_cup", "held/solo_cup"):  # fmt: skip
            assert len(got[f"/rollout_{i}/{entity}"]) == 6, entity
    bundle = default_bundle()
    context = got["/rollout_0/camera/reason"][0]["AnnotationContext:context"][0]
    labels = {c["class_id"]: c["class_description"]["info"]["label"] for c in context}
    spillage = bundle.risk_lut.reasons.index("spillage")
    assert labels[spillage + REASON_OFFSET] == "spillage" and labels[0] == "no depth"
    image = got["/rollout_5/camera/reason/solo_cup"][3]
    size = image["SegmentationImage:format"][0]
    ids = np.array(image["SegmentationImage:buffer"][0], np.uint8).view(np.uint16)
    assert ids.size == size["width"] * size["height"] and set(np.unique(ids)) <= set(labels)
    categories = got["/rollout_0/camera/category"]
    context = next(r for r in categories if "AnnotationContext:context" in r)
    names = {
        c["class_description"]["info"]["label"] for c in context["AnnotationContext:context"][0]
    }
    assert {"laptop", "solo cup", "unknown object"} <= names
    points = got["/world/map/solo_cup"][0]
    radii = np.array(points["Points3D:radii"])
    assert len(points["Points3D:positions"]) == len(radii) > 50 and (radii <= 0.5).all()
    rollouts = got["/world/rollouts/solo_cup"][0]
    assert len(rollouts["LineStrips3D:strips"]) == 7 and len(rollouts["LineStrips3D:colors"]) == 7
    assert len(got["/world/samples/solo_cup"][0]["LineStrips3D:strips"]) > 7  # MPPI's samples
    plan = got["/world/plan/solo_cup"][0]["LineStrips3D:strips"][0]
    assert len(plan) == 6 and not any(p.name.endswith(".tmp") for p in out.parent.iterdir())
