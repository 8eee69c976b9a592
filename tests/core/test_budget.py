"""The memory budget: sizes parsed, the budget in force, every count refused at its edge
(one byte over the budget: refused; at it: allowed), before any work."""

import math

import numpy as np
import pytest

from jaxrisk.core.budget import (
    DEFAULT,
    ENV,
    BudgetError,
    budget,
    check_budget,
    memory_budget,
    parse_size,
)
from jaxrisk.plan import CEM, MPPI, GradientPlanner
from jaxrisk.plan.corridor import (
    GRID_CELL_BYTES,
    QP_ENTRY_BYTES,
    SAMPLE_BYTES,
    CorridorPlanner,
    check_corridor_budget,
)
from jaxrisk.plan.paths import WAYPOINT_BYTES, check_plan_budget


@pytest.mark.parametrize(
    "text, want",
    [("4GiB", 4 * 2**30), ("512MiB", 512 * 2**20), ("2e9", 2e9), ("1.5 GB", 1.5e9),
     ("100", 100.0), (1024, 1024.0), ("0", math.inf), ("none", math.inf)],
)  # fmt: skip
def test_sizes(text, want):
    assert parse_size(text) == want


@pytest.mark.parametrize("text", ["x", "-1GiB", "4 parsecs", "", "nan", True])
def test_bad_sizes_name_the_value(text):
    with pytest.raises(ValueError, match="size such as|≥ 0"):
        parse_size(text)


def test_the_budget_in_force(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert budget() == DEFAULT == 4 * 2**30
    monkeypatch.setenv(ENV, "8GiB")
    assert budget() == 8 * 2**30
    with memory_budget("1KiB"):
        assert budget() == 1024
        with memory_budget("none"):
            assert budget() == math.inf
        assert budget() == 1024
    assert budget() == 8 * 2**30
    monkeypatch.setenv(ENV, "lots")
    with pytest.raises(ValueError, match=ENV):
        budget()


def test_a_refusal_names_the_count_the_estimate_and_the_budget():
    with memory_budget("1GiB"), pytest.raises(BudgetError) as err:
        check_budget("--samples 99: 99 candidates", 3 * 2**30, "fewer samples")
    text = str(err.value)
    assert "--samples 99" in text and "3 GiB" in text and "1 GiB" in text
    assert "fewer samples" in text and "--memory-budget" in text
    with memory_budget("1GiB"), pytest.raises(BudgetError, match="unbounded"):
        check_budget("x", math.inf)
    with memory_budget("1GiB"), pytest.raises(BudgetError):
        check_budget("x", float("nan"))  # never allowed by a failed estimate


def _edge(estimate, check) -> None:
    """``check()`` allowed with the budget at exactly its estimate, refused one byte below."""
    with memory_budget(estimate):
        check()
    with memory_budget(estimate - 1), pytest.raises(BudgetError):
        check()


@pytest.mark.parametrize("planner", [MPPI(samples=1000), CEM(samples=1000, elites=10),
                                     GradientPlanner(restarts=7)])  # fmt: skip
def test_sampling_planners_at_the_edge(planner):
    horizon = 50
    count = getattr(planner, "samples", None) or planner.restarts
    _edge(count * (horizon + 1) * WAYPOINT_BYTES, lambda: check_plan_budget(planner, horizon))


def test_the_corridor_planners_counts_at_the_edge():
    length = 0.7
    big = CorridorPlanner(dt=1e-4, speed=0.2, pieces=4, grid=8)
    samples = length / big.speed / big.dt + 2
    # the samples' estimate dominates: the other two fit
    assert samples * SAMPLE_BYTES > (3 * 4 * 6) ** 2 * QP_ENTRY_BYTES
    _edge(samples * SAMPLE_BYTES, lambda: check_corridor_budget(big, 4, length))
    pieces = CorridorPlanner(pieces=300, dt=1.0, grid=8)
    size = 3 * 300 * (pieces.curve.degree + 1)
    _edge(size**2 * QP_ENTRY_BYTES, lambda: check_corridor_budget(pieces, 300, 0.001))
    grid = CorridorPlanner(pieces=2, dt=1.0, grid=400)
    _edge(400**3 * GRID_CELL_BYTES, lambda: check_corridor_budget(grid, 2, 0.001))


def test_the_default_budget_refuses_the_counts_that_took_a_machine_down():
    """dt 1e-7 (18.5 GB and the OOM killer), 100,000 pieces, speed 1e-9, horizon 200,000,
    20,000,000 samples — each refused by the default budget; the defaults all pass."""
    with memory_budget(DEFAULT):
        for planner, pieces in ((CorridorPlanner(dt=1e-7), 16), (CorridorPlanner(speed=1e-9), 16),
                                (CorridorPlanner(pieces=100_000), 100_000)):  # fmt: skip
            with pytest.raises(BudgetError):
                check_corridor_budget(planner, pieces, 0.7)
        with pytest.raises(BudgetError, match="horizon 200,000"):
            check_plan_budget(MPPI(), 200_000)
        with pytest.raises(BudgetError, match="samples 20,000,000"):
            check_plan_budget(MPPI(samples=20_000_000), 16)
        check_corridor_budget(CorridorPlanner(), 16, 2.0)
        check_plan_budget(MPPI(), 16)
        check_plan_budget(GradientPlanner(), 16)
    assert np.isfinite(DEFAULT)


def test_frames_at_the_edge():
    from jaxrisk.core.budget import FRAME_PIXEL_BYTES, HELD_PIXEL_BYTES, check_frame_memory

    estimate = 16 * 480 * 640 * (FRAME_PIXEL_BYTES + 2 * HELD_PIXEL_BYTES)
    _edge(estimate, lambda: check_frame_memory("--chunk 16", 16, 480, 640, 2))
    with memory_budget(DEFAULT):
        check_frame_memory("--chunk 16", 16, 1080, 1920, 2)  # a 1080p recording at the default


def test_training_at_the_edge():
    """Parameters (value, gradient, Adam moments) and one step's rows, per ensemble member;
    a batch is at most the training rows there are."""
    from jaxrisk.core.likelihood import RiskFieldConfig
    from jaxrisk.train.fit import TrainConfig, check_training_budget

    model = RiskFieldConfig(features=64, heads=8)
    cfg = TrainConfig(batch_size=4096)
    with memory_budget(DEFAULT):
        check_training_budget(model, cfg, rows=10**6, members=5)  # the documented ensemble
        with pytest.raises(BudgetError, match="--ensemble 1000 "):
            check_training_budget(model, cfg, rows=10**6, members=1000)
        check_training_budget(model, TrainConfig(batch_size=10**9), rows=100, members=1)
        with pytest.raises(BudgetError, match="--batch-size 65,536 rows"):  # paper size
            check_training_budget(RiskFieldConfig(), TrainConfig(), rows=10**6, members=1)


def test_no_limit_allows_anything():
    with memory_budget("none"):
        check_budget("x", math.inf)
        check_plan_budget(MPPI(samples=10**12), 10**6)
