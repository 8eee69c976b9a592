"""The named setups the documentation's code blocks run from (``<!-- setup: NAME -->`` at
the top of a page): small synthetic stand-ins, built in the current folder, for what a
user brings — a bundle on disk, frames, an observation, recordings, a checkpoint.

Every setup returns the names the page's blocks use; ``tests/test_docs.py`` runs the
blocks of each page, in order, in one namespace started from them.
"""

import os

import numpy as np

from jaxrisk.world import demo
from jaxrisk.world.demo_plan import scene_observation
from jaxrisk.world.sim import World


def _scene(seed: int = 0) -> tuple[World, dict]:
    world = World()
    return world, scene_observation(world, demo.table_scene(world), np.random.default_rng(seed))


def _crossings(n: int, t: int, m: int, z: float, rng) -> np.ndarray:
    """``[n, t, m, 3]`` held positions crossing the table at height ``z``."""
    x = np.zeros((n, t, m, 3), np.float32)
    x[..., 0] = np.linspace(-0.35, 0.35, t)[None, :, None]
    x[..., 1] = rng.uniform(-0.2, 0.2, size=(n, 1, m))
    x[..., 2] = z
    return x


def rollouts() -> dict:
    """``b = 4`` rollouts × ``t = 3`` frames of the demo scene, the embedded bundle saved as
    ``my_bundle/``, held positions for one and two held objects."""
    from jaxrisk import default_bundle, save_bundle

    world, obs = _scene()
    rng = np.random.default_rng(1)
    b, t = 4, 3
    features = np.broadcast_to(obs["features"], (b, t, *obs["features"].shape[1:])).copy()
    depth = np.broadcast_to(obs["depth"], (b, t, *obs["depth"].shape[1:])).copy()
    bundle = default_bundle()
    save_bundle("my_bundle", bundle)
    fx, fy, cx, cy = (float(v) for v in obs["intrinsics"])
    z = demo.carry_z(world)
    return dict(
        bundle=bundle,
        features=features,
        depth=depth,
        fx=fx, fy=fy, cx=cx, cy=cy,
        k=obs["intrinsics"],
        positions=_crossings(b, t, 2, z, rng),  # "solo cup", "knife"
        pos=_crossings(b, t, 1, z, rng),
        candidates=_crossings(b, t, 1, z, rng),
        futures=_crossings(2 * b, t, 1, z, rng).reshape(2, b, t, 1, 3),
        rmap=_map(bundle, obs),
    )  # fmt: skip


def _map(bundle, obs):
    from jaxrisk import build_risk_map, held_objects

    return build_risk_map(
        bundle,
        obs["features"],
        obs["depth"],
        held_objects(bundle, ["solo cup"]),
        intrinsics=obs["intrinsics"],
    )


def observation() -> dict:
    """One observation of the demo scene (``features [t, h, w, c]``, ``depth [t, H, W]``,
    camera poses), the embedded bundle as ``my_bundle/``, 64 candidate paths, start, goal."""
    from jaxrisk import default_bundle, save_bundle

    world, obs = _scene()
    save_bundle("my_bundle", default_bundle())
    z = demo.carry_z(world)
    fx, fy, cx, cy = (float(v) for v in obs["intrinsics"])
    return dict(
        bundle=default_bundle(),
        features=obs["features"],
        depth=obs["depth"],
        fx=fx, fy=fy, cx=cx, cy=cy,
        K=obs["intrinsics"],
        camera_to_world=np.eye(4, dtype=np.float32)[None],
        rollouts=_crossings(64, 16, 1, z, np.random.default_rng(2)),
        start=np.array([-0.35, 0.0, z]),
        goal=np.array([0.35, 0.0, z]),
    )  # fmt: skip


def backbone() -> dict:
    """A tiny random DINOv3 checkpoint in ``dinov3-vitl16/`` (a ``save_pretrained`` folder)
    and a bundle of its width in ``bundle_trained_on_dinov3_features/``; RGB-D frames,
    reference images and masks, normalised pixels."""
    from jaxrisk import RiskFieldConfig, random_bundle, save_bundle
    from jaxrisk.backbone.config import DINOv3Config
    from jaxrisk.backbone.loading import random_checkpoint

    random_checkpoint("dinov3-vitl16", DINOv3Config.tiny(), 0)
    names = ("solo cup", "laptop", "table", "knife")
    save_bundle("bundle_trained_on_dinov3_features", random_bundle(RiskFieldConfig.tiny(), names))
    rng = np.random.default_rng(0)
    b, t, h, w = 2, 2, 32, 48
    k = np.array([40.0, 40.0, w / 2, h / 2], np.float32)
    ref_mask = np.zeros((1, h, w), bool)
    ref_mask[:, 8:24, 16:32] = True
    return dict(
        pixel_values=rng.normal(size=(1, 3, h, w)).astype(np.float32),
        rgb=rng.integers(0, 256, (b, t, h, w, 3), dtype=np.uint8),
        depth=rng.uniform(0.4, 1.5, (b, t, h, w)).astype(np.float32),
        ref_rgb=rng.integers(0, 256, (1, h, w, 3), dtype=np.uint8),
        ref_mask=ref_mask,
        k=k,
        pos=_crossings(b, t, 1, 0.6, rng),
    )


def recordings() -> dict:
    """An authors'-layout recording at ``data/zed/shelf_full`` (RGB PNGs, depth in mm,
    validity masks, intrinsics); the embedded bundle."""
    from tests import sources_fixtures

    os.makedirs("data/zed", exist_ok=True)
    scene = sources_fixtures.authors_folder("data/zed", sources_fixtures.frames())
    os.rename(scene, "data/zed/shelf_full")
    return {}


def dataset() -> dict:
    """A tiny DINOv3, a bundle of its width and three recordings listed in
    ``recordings.txt``."""
    from jaxrisk.backbone.model import DINOv3
    from jaxrisk.storage.bundles import load_bundle
    from tests import batch_fixtures

    batch_fixtures.dataset(".", [3, 2, 4])
    checkpoint = batch_fixtures.tiny_checkpoint("dino")
    bundle = load_bundle(batch_fixtures.bundle("bundle"))
    return dict(backbone=DINOv3.from_pretrained(checkpoint), bundle=bundle)


def checkpoint() -> dict:
    """A checkpoint in the original authors' format (``best.pt``: a ``torch.save``d dict
    with the state dict under ``model`` and the config under ``cfg``) of a small network."""
    import torch

    from tests.torch_reference import TorchRiskField

    torch.manual_seed(0)
    net = TorchRiskField(features=48, heads=6, layers=2, projection=12, hidden=16, controls=10)
    cfg = {"model": {"num_heads": 6, "max_dist": 0.5}}
    torch.save({"model": net.eval().state_dict(), "cfg": cfg, "epoch": 49}, "best.pt")
    return {}
