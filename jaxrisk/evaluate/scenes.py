"""Held-out scenes of the synthetic world for the two protocols of :mod:`jaxrisk.evaluate`.

Every scene and every other random draw of the evaluation comes from its own stream
(:func:`evaluation_rng`: ``[HELD_OUT, seed, *key, len(key)]`` — never equal to a training
recording's ``[world seed, i]``, whose length and last word differ; a test checks the
states), so layouts, object mixes and start/goal pairs are new to any bundle trained on
the world.

- **Value scenes** (the paper's Table 1): one held object and five objects around its
  start, sized as the training recordings' objects are, one at each of the five hazard
  levels of the held object in the demonstrator's own table (0, ¼, ½, ¾, 1: ratings 5…1).
  Candidate k carries the held object from the start to a random gap (2–4 cm: the paper's
  streams, which come right up to what they approach; or a range of your own, e.g.
  2–20 cm) short of object k. The raters judge a stream by the demonstrator's own risk of
  its approach (:func:`~jaxrisk.evaluate.raters.approach_risk`), so both what is
  approached and how closely decide the order.
- **Trajectory scenes** (the paper's Table 2): a scene as the training recordings have it,
  a hazardous (held, via) pair and a place beyond "via"; the demonstrator's own carry from
  pick to place is the reference. Cluttered scenes (``crowd``) have one or more objects
  more beside the carry's line, so the demonstration passes several central objects.
"""

from dataclasses import dataclass

import numpy as np

from jaxrisk.evaluate.raters import approach_risk, carried_positions, path_metrics
from jaxrisk.world.demonstrator import clear_path, demonstration, hazardous_pairs
from jaxrisk.world.sim import Box, World

HELD_OUT = 0x4E57  # the evaluation's stream tag
HELD_SIZE = np.array([0.07, 0.07, 0.1])  # the carried object in value scenes (a cup)
GAPS = (0.02, 0.04)  # m: how far short of its object a value candidate stops (the paper's)


def evaluation_rng(seed: int, *key: int) -> np.random.Generator:
    """The evaluation's random stream ``key`` under ``seed``: ``[HELD_OUT, seed, *key,
    len(key)]`` (the length last, so no two keys — nor a training recording's two-word
    ``[world seed, i]`` — share a stream)."""
    return np.random.default_rng([HELD_OUT, int(seed), *(int(k) for k in key), len(key)])


def held_out_rng(world: World, protocol: int, i: int) -> np.random.Generator:
    """Held-out scene ``i`` of ``protocol`` (0 value, 1 trajectory, 2 tuning, 3 value
    tuning, 4 trajectory on unseen objects)."""
    return evaluation_rng(world.cfg.seed, 0, protocol, i)


def movable(world: World) -> np.ndarray:
    """Categories that are not support surfaces (tables, shelves: never carried or passed)."""
    return np.flatnonzero(~world.attributes[:, world._support].astype(bool))


def five_level_held(world: World) -> np.ndarray:
    """Held categories with a movable partner at each of the five hazard levels."""
    mov = movable(world)
    levels = np.unique(world.hazard[np.ix_(mov, mov)])
    return np.array([k for k in mov if len(np.unique(world.hazard[k, mov])) == len(levels)])


@dataclass
class ValueScene:
    """One value scene: ``boxes`` (five objects), the held category, its start ``[2]``,
    the five candidates' end points ``[5, 2]``, ``hazard [5]`` (the demonstrator's hazard
    of the object each candidate ends beside) and ``raters [5]`` (the raters' risk of each
    candidate: :func:`~jaxrisk.evaluate.raters.approach_risk`)."""

    held: int
    boxes: list[Box]
    start: np.ndarray
    ends: np.ndarray
    hazard: np.ndarray
    raters: np.ndarray


def value_scene(
    world: World, i: int, gaps: tuple[float, float] = GAPS, stream: int = 0
) -> ValueScene:
    """Held-out value scene ``i``: the five objects on a ring 0.45–0.6 m around the start
    (one per 72°), sized as the training recordings' objects (4–7 cm across, 3–12 cm
    tall); candidate k ends a uniform random gap in ``gaps`` (metres) short of object k's
    nearest face. ``stream`` 0: the test scenes; 3: the tuning scenes of the protocol's
    own settings (the camera's zoom)."""
    rng = held_out_rng(world, stream, i)
    held = int(rng.choice(five_level_held(world)))
    mov = movable(world)
    row = world.hazard[held, mov]
    cats = [int(rng.choice(mov[row == level])) for level in np.unique(row)]
    rng.shuffle(cats)
    start, turn = np.zeros(2), rng.uniform(0, 2 * np.pi)
    boxes, ends = [], []
    for k, cat in enumerate(cats):
        angle = turn + 2 * np.pi * k / len(cats) + rng.uniform(-0.2, 0.2)
        direction = np.array([np.cos(angle), np.sin(angle)])
        size = world.random_box(cat, start, rng).size  # as the recordings' objects
        centre = start + rng.uniform(0.45, 0.6) * direction
        boxes.append(Box(cat, centre, size))
        ends.append(centre - (0.5 * size[:2].max() + rng.uniform(*gaps)) * direction)
    ends = np.array(ends)
    lift = world.cfg.carry_height
    risk = approach_risk(world, held, boxes, carried_positions(world, ends, lift, HELD_SIZE[2]))
    return ValueScene(held, boxes, start, ends, world.hazard[held, cats], risk)


def candidate_path(scene: ValueScene, k: int, frames: int) -> np.ndarray:
    """Candidate ``k``: ``[frames, 2]`` evenly from the start to beside object k."""
    s = np.linspace(0.0, 1.0, frames)[:, None]
    return scene.start + s * (scene.ends[k] - scene.start)


@dataclass
class TrajectoryScene:
    """One trajectory scene: the static ``boxes`` (the held one among them, at its pick),
    the held index, ``pick``/``place`` ``[2]``, the demonstration ``path [T, 2]`` with its
    ``lift [T]`` (metres above the table), the central objects it passed and ``via``, the
    hazardous object the place was set beyond."""

    boxes: list[Box]
    held: int
    pick: np.ndarray
    place: np.ndarray
    path: np.ndarray
    lift: np.ndarray
    central: list[int]
    via: int | None = None

    def others(self) -> list[Box]:
        """The scene without the held object: what a camera sees before the pick."""
        return [b for j, b in enumerate(self.boxes) if j != self.held]


def trajectory_scene(
    world: World, i: int, stream: int = 1, via: np.ndarray | None = None,
    held: np.ndarray | None = None, crowd: int = 0,
) -> TrajectoryScene:  # fmt: skip
    """Held-out trajectory scene ``i``: a hazardous (held, via) pair where the scene has
    one (as the training recordings, the place beyond "via"), the demonstrator's carry.
    ``stream`` 1: the test scenes; 2: the tuning scenes of the baselines; 4: the unseen
    objects' test scenes; 5: the cluttered test scenes. ``via`` / ``held`` (``[q]`` bools
    over categories): the pair's passed / carried object must be of a flagged category
    (None: any). ``crowd``: 1 to ``crowd`` objects more (of ``held``'s flagged categories,
    when given) beside the straight line, 15–85 % of the way (:func:`crowd_line`), drawn
    again (up to 20 times, else none) until the demonstration passes more central objects
    by its law (:func:`passes`)."""
    rng = held_out_rng(world, stream, i)
    held_flags = held
    while True:
        boxes = world.scene(rng)
        risky = [
            (h, v)
            for h, v in hazardous_pairs(world, boxes)
            if (via is None or via[boxes[v].category]) and (held is None or held[boxes[h].category])
        ]
        if risky:
            break
    half = world.half_extent()
    for _ in range(100):
        held, via = risky[int(rng.integers(len(risky)))]
        start = boxes[held].center
        place = start + (boxes[via].center - start) * rng.uniform(1.7, 2.3)
        place = place + rng.normal(scale=0.02, size=2)
        if np.all(np.abs(place) <= half) and np.linalg.norm(place - start) > 0.3:
            break
    place = np.clip(place, -half, half)
    straight = np.stack([boxes[held].center, place])
    clear_path(world, boxes, {held, via}, straight, rng, margin=0.2)
    path, lift, central = demonstration(world, boxes, held, place, rng)
    for _ in range(20 if crowd else 0):  # a crowd the demonstration can pass by its law
        count = int(rng.integers(1, crowd + 1))
        more = boxes + crowd_line(world, boxes, straight, count, rng, allowed=held_flags)
        carry = demonstration(world, more, held, place, rng)
        if len(carry[2]) > len(central) and passes(world, more, held, carry, place):
            boxes, (path, lift, central) = more, carry
            break
    clear_path(world, boxes, {held, *central}, path, rng)
    held_box, central_boxes, via_box = boxes[held], [boxes[c] for c in central], boxes[via]
    kept = [b for b in boxes if np.all(np.abs(b.center) < 10)]  # bystanders off the table
    index = {id(b): j for j, b in enumerate(kept)}
    return TrajectoryScene(
        kept,
        index[id(held_box)],
        path[0].copy(),
        path[-1].copy(),  # where the demonstration puts it down: every method's goal
        path,
        lift,
        [index[id(b)] for b in central_boxes],
        index.get(id(via_box)),
    )


def passes(world: World, boxes: list[Box], held: int, carry: tuple, place) -> bool:
    """Whether the demonstration ``carry`` (path, lift, central) touches no object and
    passes each central one at its clearance law, within 3σ of its noise (6 cm): one way
    round one object can bring the carry onto another."""
    path, lift, central = carry
    others = [b for j, b in enumerate(boxes) if j != held]
    positions = carried_positions(world, path, lift, boxes[held].size[2])
    m = path_metrics(world, boxes[held], others, positions, place)
    gaps = [m["clearance"][c - (c > held)] for c in central]  # index among the others
    return m["collisions"] == 0 and min(gaps, default=0.0) >= -0.06


def crowd_line(
    world: World, boxes: list[Box], line: np.ndarray, count: int, rng, allowed=None
) -> list[Box]:
    """Up to ``count`` new boxes (movable categories, ``allowed`` ``[q]`` bools when given)
    beside the segment ``line [2, 2]``: a random 15–85 % of the way along it, at most 6 cm
    to its side, each more than 10 cm from every box on the table (3 cm apart at least:
    objects are 4–7 cm across) and from the segment's ends. Fewer where there is no room."""
    mov = movable(world)
    if allowed is not None:
        mov = mov[np.asarray(allowed, bool)[mov]]
    a, b = np.asarray(line[0], np.float64), np.asarray(line[-1], np.float64)
    normal = np.array([a[1] - b[1], b[0] - a[0]]) / max(np.linalg.norm(b - a), 1e-9)
    half = world.half_extent()
    taken = [x.center for x in boxes if np.all(np.abs(x.center) < 10)] + [a, b]
    added = []
    for _ in range(count):
        for _ in range(100):
            c = a + rng.uniform(0.15, 0.85) * (b - a) + rng.uniform(-0.06, 0.06) * normal
            if np.all(np.abs(c) <= half) and all(np.linalg.norm(c - t) > 0.1 for t in taken):
                added.append(world.random_box(int(rng.choice(mov)), c, rng))
                taken.append(c)
                break
    return added
