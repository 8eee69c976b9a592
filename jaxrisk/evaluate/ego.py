"""Streams for the value protocol, seen by a camera that travels with the held object.

The paper's value streams are filmed close to what the held object approaches, so the
approached object fills a good part of the last frames (and P75 of a frame sees it). The
synthetic world's camera looks straight down; here it rides above the held object,
``look_ahead`` metres ahead of it along its motion, ``camera_height`` above the table.
"""

import dataclasses

import numpy as np

from jaxrisk.world.sim import Box, World


def ego_world(world: World, camera_height: float, zoom: float = 1.0) -> World:
    """The same categories and features as ``world``, the camera ``camera_height`` above
    the table with ``zoom`` times its focal length."""
    cfg = dataclasses.replace(world.cfg, camera_height=camera_height, focal=zoom * world.cfg.focal)
    return World(cfg, world.demonstrator)


def stream(
    ego: World,
    boxes: list[Box],
    held: Box,
    path: np.ndarray,
    rng: np.random.Generator,
    look_ahead: float,
) -> dict:
    """Render ``held`` carried along ``path [T, 2]`` among ``boxes``.

    Returns:
        ``features [T, h, w, c]``, ``depth [T, H, W]``, ``valid [T, H, W]`` (the held
        object's own pixels excluded), ``mask [T, H, W]`` (0: table, k + 1: ``boxes[k]``,
        ``len(boxes) + 1``: the held object), ``position [T, 3]`` (its top-face centre in
        each frame's camera frame).
    """
    motion = np.asarray(path[-1] - path[0], np.float64)
    norm = np.linalg.norm(motion)
    ahead = motion / norm * look_ahead if norm > 0 else np.zeros(2)
    out = dict(features=[], depth=[], valid=[], mask=[], position=[])
    z = ego.cfg.camera_height
    for p in path:
        eye = p + ahead
        frame = [Box(b.category, b.center - eye, b.size, b.lift) for b in boxes]
        frame.append(Box(held.category, p - eye, held.size, held.lift))
        depth, mask = ego.render(frame, rng)
        _, grid = ego.frame_features(frame, mask, rng)
        out["features"].append(grid)
        out["depth"].append(depth)
        out["valid"].append(mask != len(frame))
        out["mask"].append(mask)
        out["position"].append([*(p - eye), frame[-1].top(z)])
    kinds = dict(valid=bool, mask=np.int32)
    return {k: np.asarray(v, kinds.get(k, np.float32)) for k, v in out.items()}
