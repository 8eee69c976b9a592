"""The careful demonstrator of the synthetic world: pick → place episodes as recordings.

It carries an object from pick to place past *central* objects (within 0.1 m of the
straight pick → place line) and keeps, at its closest approach, the world's
hazard-dependent clearance (:meth:`jaxrisk.world.sim.World.clearance`); bystanders are
moved off the path so each pair gets one controlled clearance.
"""

import numpy as np

from jaxrisk.readers.recording import Recording
from jaxrisk.world.sim import TABLE, Box, World


def clear_path(world: World, boxes, keep, path, rng, margin=0.15):
    """Move bystanders off the carried path: only the demonstrator's central objects
    come near it (one controlled clearance per pair). ``path`` is ``[T, 2]``."""
    # dense polyline: the frames plus the straight pick → place segment
    fine = np.linspace(0, 1, 8)[:, None]
    pts = np.concatenate([a + fine * (b - a) for a, b in zip(path[:-1], path[1:], strict=True)])
    pts = np.concatenate([pts, path[0] + fine * (path[-1] - path[0])])

    def reach(c, size):
        return np.linalg.norm(pts - c, axis=-1).min() - 0.5 * np.linalg.norm(size[:2])

    half = world.half_extent()
    for j, box in enumerate(boxes):
        if j in keep or reach(box.center, box.size) > margin:
            continue
        for _ in range(200):
            c = rng.uniform(-half, half)
            if reach(c, box.size) > margin and all(
                np.linalg.norm(c - b.center) > 0.1 for k, b in enumerate(boxes) if k != j
            ):
                box.center = c
                break
        else:
            box.center = np.array([50.0, 50.0])  # no room: off the table, out of view


def demonstration(world: World, boxes, held: int, place, rng):
    """Centres of ``boxes[held]`` over the carried frames, avoiding central objects.

    Returns ``(path[T, 2], lift[T], central)``: the path from its position to
    ``place``, the height above the table per frame and the indices of the boxes
    the demonstrator treated as central (within 0.1 m of the
    straight pick → place line), each passed at its hazard-dependent clearance.
    """
    cfg = world.cfg
    start, end = boxes[held].center.copy(), np.asarray(place, np.float64)
    line = end - start
    length = np.linalg.norm(line)
    along, normal = line / length, np.array([-line[1], line[0]]) / length
    s = np.linspace(0.0, 1.0, cfg.frames)
    offset = np.zeros(cfg.frames)
    # lift off at the pick, carry, set down at the place (pick/place are on the table)
    ramp = np.clip(np.minimum(s, 1.0 - s) / 0.15, 0.0, 1.0)
    lift = cfg.carry_height * ramp * ramp * (3.0 - 2.0 * ramp)
    central = []
    h_held = boxes[held].size[2]
    for j, box in enumerate(boxes):
        if j == held:
            continue
        rel = box.center - start
        t = float(np.clip(rel @ along / length, 0, 1))
        lateral = float(rel @ normal)
        # central as the pipeline sees it: some part of the box within 0.1 m of the line
        reach = np.linalg.norm(rel - t * line) - 0.5 * np.linalg.norm(box.size[:2])
        if reach > 0.1 or not 0.1 < t < 0.9:
            continue
        central.append(j)
        d_min = world.clearance(boxes[held].category, box.category, rng)
        along_gap = length * (s - t)  # along-line distance of each frame to the object
        near = np.abs(along_gap) < d_min + 0.05
        # lower the carried object to the central object's height while passing it, so
        # the clearance is mostly horizontal and the demonstrator controls it
        pass_lift = max(0.01, box.size[2] - h_held)
        lift = np.maximum(np.where(near, np.minimum(lift, pass_lift), lift), 0.0)
        dz = pass_lift + h_held - box.size[2]
        r = max(np.sqrt(max(d_min**2 - dz**2, 0.0)), 0.6 * d_min)  # mostly horizontal
        # go round the object on a circle of radius r: the closest approach is r
        side = -np.sign(lateral) if lateral != 0 else 1.0
        arc = lateral + side * np.sqrt(np.maximum(r**2 - along_gap**2, 0.0))
        inside = np.abs(along_gap) < r
        push = inside & (side * (arc - offset) > 0)
        offset = np.where(push, arc, offset)
    path = start + s[:, None] * line + offset[:, None] * normal
    return path, lift, central


def episode_frames(world: World, boxes, held, via, place, rng):
    """Frames of one pick → place: (boxes per frame, held index or −1 per frame, central)."""
    cfg = world.cfg
    # only the "via" object near the straight corridor, then nothing else near the path
    straight = np.stack([boxes[held].center, np.asarray(place, np.float64)])
    clear_path(world, boxes, {held, via}, straight, rng, margin=0.2)
    path, lift, central = demonstration(world, boxes, held, place, rng)
    clear_path(world, boxes, {held, *central}, path, rng)
    frames, held_ids = [], []
    for _ in range(cfg.idle_frames):
        frames.append([Box(b.category, b.center.copy(), b.size, b.lift) for b in boxes])
        held_ids.append(-1)
    for p, up in zip(path, lift, strict=True):
        moved = [Box(b.category, b.center.copy(), b.size, b.lift) for b in boxes]
        moved[held].center, moved[held].lift = p, float(up)
        frames.append(moved)
        held_ids.append(held)
    boxes[held].center = path[-1].copy()
    for _ in range(cfg.idle_frames):
        frames.append([Box(b.category, b.center.copy(), b.size, b.lift) for b in boxes])
        held_ids.append(-1)
    return frames, held_ids, central


def hazardous_pairs(world: World, boxes) -> list[tuple[int, int]]:
    """Every ordered (held, scene) index pair of ``boxes`` with a hazard above 0."""
    cats = [b.category for b in boxes]
    return [
        (i, j)
        for i in range(len(boxes))
        for j in range(len(boxes))
        if i != j and world.hazard[cats[i], cats[j]] > 0
    ]


def demonstrated(
    world: World,
    seed: int,
    count: int = 2,
    held_category: int | None = None,
    via_category: int | None = None,
):
    """The pick → place episodes of recording ``seed``, without rendering.

    ``held_category``: every episode carries an object of this category (it replaces one
    of the scene's objects); ``via_category`` (with it): every episode passes an object
    of this category; None: the demonstrator's own choice.

    Returns ``(rng, boxes, frames, held_ids, truth, carried)``: the generator as rendering
    continues with it, the scene, the frames of boxes, the held id per frame (1-based, −1:
    nothing held), the simulator's truth per episode and, per episode, ``dict(boxes=`` the
    scene as the carry starts ``, held=, path=, lift=, central=)`` (indices into boxes).
    """
    rng = np.random.default_rng([world.cfg.seed, seed])
    boxes = world.scene(rng)
    if held_category is not None:
        boxes[0].category = int(held_category)
        if via_category is not None:
            boxes[1].category = int(via_category)
    frames, held_ids, truth, carried = [], [], [], []
    for _ in range(count):
        # place beyond another object ("via"), so that the path passes it
        # demonstrations favour hazardous pairs (60 %), where there is one in the scene
        risky = hazardous_pairs(world, boxes)
        if held_category is not None:
            risky = [(i, j) for i, j in risky if boxes[i].category == held_category] or [
                (0, j) for j in range(1, len(boxes))
            ]
        want_risky = bool(risky) and rng.uniform() < 0.6
        for _ in range(100):
            if held_category is not None and via_category is not None:
                held, via = 0, 1
            elif want_risky:
                held, via = risky[int(rng.integers(len(risky)))]
            elif held_category is not None:
                held, via = 0, int(rng.integers(1, len(boxes)))
            else:
                held, via = (int(i) for i in rng.choice(len(boxes), size=2, replace=False))
            start = boxes[held].center
            place = start + (boxes[via].center - start) * rng.uniform(1.7, 2.3)
            place += rng.normal(scale=0.02, size=2)
            if np.all(np.abs(place) <= world.half_extent()):
                break
        place = np.clip(place, -world.half_extent(), world.half_extent())
        f, h, central = episode_frames(world, boxes, held, via, place, rng)
        idle = world.cfg.idle_frames
        carry = f[idle : len(f) - idle]  # the carried frames
        carried.append(
            dict(
                boxes=[Box(b.category, b.center.copy(), b.size) for b in carry[0]],
                held=held,
                path=np.array([fr[held].center for fr in carry]),
                lift=np.array([fr[held].lift for fr in carry]),
                central=list(central),
            )
        )
        truth.append(
            dict(
                held=held + 1,
                central=[c + 1 for c in central],
                held_category=world.names[boxes[held].category],
                central_categories=[world.names[boxes[c].category] for c in central],
            )
        )
        frames += f
        held_ids += [x + 1 if x >= 0 else -1 for x in h]
    return rng, boxes, frames, held_ids, truth, carried


def recording(
    world: World,
    seed: int,
    episodes: int = 2,
    held_category: int | None = None,
    via_category: int | None = None,
) -> tuple[Recording, list[dict]]:
    """One scene, ``episodes`` pick → place demonstrations (of ``held_category`` past
    ``via_category`` when given, see :func:`demonstrated`). Returns the recording and,
    per episode, the simulator's truth (held/central object ids and categories)."""
    rng, boxes, frames, held_ids, truth, _ = demonstrated(
        world, seed, episodes, held_category, via_category
    )
    depth, masks, rgb, feats, grids = [], [], [], [], []
    for fb in frames:
        d, m = world.render(fb, rng)
        of, g = world.frame_features(fb, m, rng)
        depth.append(d), masks.append(m), rgb.append(world.rgb(fb, m, d))
        feats.append(of), grids.append(g)
    categories = (TABLE,) + tuple(world.names[b.category] for b in boxes)
    rec = Recording(
        depth=np.stack(depth),
        masks=np.stack(masks),
        intrinsics=world.cfg.intrinsics,
        object_ids=np.arange(len(categories), dtype=np.int32),
        categories=categories,
        held=np.array(held_ids, np.int32),
        rgb=np.stack(rgb),
        object_features=np.stack(feats),
        feature_grid=np.stack(grids),
    )
    return rec, truth
