"""``jaxrisk example``: a synthetic batch scored with a random-weight model."""

import argparse

import numpy as np

from jaxrisk.cli.help import check_output_set, positive_int
from jaxrisk.cli.logs import log
from jaxrisk.cli.score import ranking_summary, timed_call, write_result_set


def _example_batch(bundle, b: int, t: int, height: int, width: int, seed: int) -> dict:
    """Synthetic feature grids near LUT centroids and a tilted-plane depth, per rollout."""
    rng = np.random.default_rng(seed)
    h, w = height // 16, width // 16
    cents = np.asarray(bundle.object_lut.centroids)
    picks = rng.integers(0, len(cents), size=(b, 1, h, w))
    feats = cents[np.broadcast_to(picks, (b, t, h, w))] + 0.1 * rng.normal(
        size=(b, t, h, w, cents.shape[1])
    )
    rows = np.linspace(0.4, 1.5, height, dtype=np.float32)[:, None]
    depth = np.broadcast_to(rows, (b, t, height, width)).copy()
    depth += rng.uniform(-0.05, 0.05, size=depth.shape).astype(np.float32)
    depth[:, :, :, : width // 20] = 0.0  # an invalid border, as real sensors have
    k = np.array([width, width, width / 2, height / 2], np.float32)
    path = np.linspace(-0.2, 0.2, t, dtype=np.float32)
    pos = np.zeros((b, t, 1, 3), np.float32)
    pos[..., 0] = path[None, :, None] + rng.uniform(-0.1, 0.1, size=(b, 1, 1))
    pos[..., 2] = 0.6
    return dict(features=feats.astype(np.float32), depth=depth, intrinsics=k, held_position=pos)


def cmd_example(args) -> int:
    from jaxrisk.core.budget import check_frame_memory
    from jaxrisk.core.bundle import random_bundle
    from jaxrisk.core.config import ScoreConfig
    from jaxrisk.core.inputs import held_objects
    from jaxrisk.core.likelihood import RiskFieldConfig
    from jaxrisk.core.scorer import Scorer
    from jaxrisk.storage.shipped import categories

    check_output_set(args.out, "values.csv", "score")
    held_count = len(args.held or ["solo cup"])
    what = f"--b {args.b} × --t {args.t}"
    check_frame_memory(what, args.b * args.t, *args.size, held_count, "fewer or smaller frames")
    bundle = random_bundle(RiskFieldConfig.small(), categories(), seed=args.seed)
    scorer = Scorer(bundle, ScoreConfig(outputs="images" if args.images else "values"))
    height, width = args.size
    batch = _example_batch(bundle, args.b, args.t, height, width, args.seed)
    held = held_objects(scorer.bundle, names=args.held or ["solo cup"])
    log().info(
        f"scoring {args.b} rollouts × {args.t} frames × {held.m} held objects at {height}×{width} "
        "(random, untrained weights: a smoke run of the pipeline)",
    )
    result, first = timed_call(scorer, batch, held)
    _, second = timed_call(scorer, batch, held)
    paths = write_result_set(args.out, result, held.names, bundle)
    print(ranking_summary(result, held.names))
    print(
        f"first call {first:.2f} s (compiles), second call {second:.3f} s; wrote {', '.join(paths)}"
    )
    return 0


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(x) for x in text.lower().split("x"))
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"size must be HxW, e.g. 128x224, got {text!r}") from err
    if h < 16 or w < 16:
        raise argparse.ArgumentTypeError(f"size must be at least 16x16, got {text!r}")
    return h, w


def add_parser(sub) -> None:
    ex = sub.add_parser(
        "example",
        help="score a synthetic batch with a random-weight model",
        examples=("jaxrisk example --out ex/ --b 8 --t 6 --size 128x224 --images",),
    )
    ex.add_argument("--out", required=True, help="output directory")
    ex.add_argument("--b", type=positive_int, default=8, help="rollouts")
    ex.add_argument("--t", type=positive_int, default=6, help="frames per rollout")
    ex.add_argument("--size", type=_size, default=(128, 224), help="frame HxW")
    ex.add_argument(
        "--held",
        action="append",
        default=None,
        help="held object name (repeatable; default: solo cup)",
    )
    ex.add_argument("--images", action="store_true", help="also write images.npz")
    ex.add_argument("--seed", type=int, default=0, help="weights and batch seed")
    ex.set_defaults(func=cmd_example)
