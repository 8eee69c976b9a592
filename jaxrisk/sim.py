"""A synthetic tabletop world with a known hazard ground truth.

Boxes of the paper's categories stand on a table seen top-down by a pinhole camera; depth
and instance masks are ray-cast (top faces), and every object gets "DINO-like" features:

    φ = unit(A·attributes(category) + σ_c · z_category + σ_v · z_view)

so categories that share hazard attributes have similar features (A: random attribute
directions; z_category fixed per category, z_view fresh per frame). A careful
demonstrator picks an object, carries it from pick to place past *central* objects and
keeps, at its closest approach, a 3-D clearance

    d_min = 0.08 m + 0.28 m · hazard(held, central) + 0.02 m · N(0, 1),

with hazard = (5 − rating) / 4 from the offline rule-based risk LUT (``jaxrisk.hazards``):
the ground truth a learned likelihood must recover. Everything is deterministic given a
seed.
"""

from dataclasses import dataclass, field

import numpy as np

from jaxrisk.hazards import load_attributes, offline_risk_lut
from jaxrisk.recording import Recording

TABLE = "table"


@dataclass(frozen=True)
class WorldConfig:
    """Camera, feature and demonstrator settings of the synthetic world."""

    features: int = 64
    height: int = 96
    width: int = 128
    stride: int = 8  # feature grid cell in pixels
    focal: float = 110.0
    camera_height: float = 1.0  # table plane depth, metres
    carry_height: float = 0.12  # held object above the table
    frames: int = 24  # held frames per pick → place
    idle_frames: int = 2  # frames with nothing held around each episode
    objects: tuple[int, int] = (4, 7)  # objects per scene besides the table
    category_noise: float = 0.2
    view_noise: float = 0.15
    seed: int = 0

    @property
    def intrinsics(self) -> np.ndarray:
        return np.array([self.focal, self.focal, self.width / 2, self.height / 2], np.float32)


@dataclass
class Box:
    category: int
    center: np.ndarray  # (x, y) on the table, metres, camera frame
    size: np.ndarray  # (sx, sy, height)
    lift: float = 0.0  # above the table (while carried)

    def top(self, table_z: float) -> float:
        return table_z - self.lift - self.size[2]


@dataclass
class World:
    """Categories, their features and the ground-truth hazard between any two."""

    cfg: WorldConfig = field(default_factory=WorldConfig)

    def __post_init__(self):
        attrs = load_attributes()
        self.names = attrs.names
        self._support = attrs.attributes.index("support")  # support surfaces are never moved
        self.attributes = attrs.values.astype(np.float32)
        self.risk = offline_risk_lut(attrs)
        rng = np.random.default_rng(self.cfg.seed)
        c = self.cfg.features
        directions = rng.normal(size=(self.attributes.shape[1], c)) / np.sqrt(c)
        offsets = rng.normal(size=(len(self.names), c)) / np.sqrt(c)
        self.signature = self.attributes @ directions + self.cfg.category_noise * offsets
        self.table = self.names.index(TABLE)
        self.hazard = 1.0 - np.asarray(self.risk.p_safe, np.float64)  # [q, q]

    def feature(self, category, rng: np.random.Generator) -> np.ndarray:
        """One view's unit feature(s) of ``category`` (int or int array)."""
        sig = self.signature[category]
        noise = self.cfg.view_noise * rng.normal(size=sig.shape) / np.sqrt(self.cfg.features)
        x = sig + noise
        return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)

    def clearance(self, held: int, scene: int, rng: np.random.Generator) -> float:
        """The demonstrator's closest 3-D distance for this pair."""
        return float(max(0.04, 0.08 + 0.28 * self.hazard[held, scene] + 0.02 * rng.normal()))

    # --- rendering ---------------------------------------------------------------------

    def render(self, boxes: list[Box], rng: np.random.Generator):
        """Depth [H, W] (metres), instance mask [H, W] (index into boxes + 1; 0 table)."""
        cfg = self.cfg
        fx, fy, cx, cy = cfg.intrinsics
        v, u = np.mgrid[0 : cfg.height, 0 : cfg.width].astype(np.float64)
        rx, ry = (u - cx) / fx, (v - cy) / fy  # the scorer's pixel convention
        depth = np.full((cfg.height, cfg.width), cfg.camera_height)
        mask = np.zeros((cfg.height, cfg.width), np.int32)
        for i, box in enumerate(boxes):
            z = box.top(cfg.camera_height)
            x, y = rx * z, ry * z
            inside = (np.abs(x - box.center[0]) <= box.size[0] / 2) & (
                np.abs(y - box.center[1]) <= box.size[1] / 2
            )
            hit = inside & (z < depth)
            depth[hit], mask[hit] = z, i + 1
        depth += 0.002 * rng.normal(size=depth.shape)  # sensor noise
        dropout = rng.uniform(size=depth.shape) < 0.01  # missing returns
        depth[dropout] = 0.0
        return depth.astype(np.float32), mask

    def frame_features(self, boxes: list[Box], mask: np.ndarray, rng):
        """Per-object features [K+1, c] (index 0 = table) and the feature grid [h, w, c]."""
        cats = np.array([self.table] + [b.category for b in boxes])
        per_object = self.feature(cats, rng)
        s = self.cfg.stride
        centres = mask[s // 2 :: s, s // 2 :: s]  # object under each cell centre
        grid = per_object[centres] + self.cfg.view_noise / 2 * rng.normal(
            size=(*centres.shape, self.cfg.features)
        ) / np.sqrt(self.cfg.features)
        grid /= np.linalg.norm(grid, axis=-1, keepdims=True)
        return per_object, grid.astype(np.float32)

    def rgb(self, boxes: list[Box], mask: np.ndarray, depth: np.ndarray) -> np.ndarray:
        cats = np.array([self.table] + [b.category for b in boxes])
        palette = np.random.default_rng(1234).integers(40, 255, size=(len(self.names), 3))
        palette[self.table] = (170, 140, 110)
        img = palette[cats[mask]].astype(np.float32)
        shade = np.clip(1.3 - 0.4 * depth / self.cfg.camera_height, 0.5, 1.2)[..., None]
        return np.clip(img * shade, 0, 255).astype(np.uint8)

    # --- scenes and demonstrations -----------------------------------------------------

    def _random_box(self, category, center, rng) -> Box:
        size = np.array([rng.uniform(0.04, 0.07), rng.uniform(0.04, 0.07), rng.uniform(0.03, 0.12)])
        return Box(int(category), np.asarray(center, np.float64), size)

    def _half_extent(self) -> np.ndarray:
        cfg = self.cfg
        return 0.4 * np.array([cfg.width, cfg.height]) / cfg.focal * cfg.camera_height

    def scene(self, rng, categories=None) -> list[Box]:
        """Boxes on the free table area, not overlapping."""
        cfg = self.cfg
        half_w, half_h = self._half_extent()
        movable = [i for i in range(len(self.names)) if not self.attributes[i, self._support]]
        n = (
            rng.integers(cfg.objects[0], cfg.objects[1] + 1)
            if categories is None
            else len(categories)
        )
        cats = rng.choice(movable, size=n, replace=False) if categories is None else categories
        boxes: list[Box] = []
        for cat in cats:
            for _ in range(200):
                c = rng.uniform([-half_w, -half_h], [half_w, half_h])
                if all(np.linalg.norm(c - b.center) > 0.13 for b in boxes):
                    break
            boxes.append(self._random_box(cat, c, rng))
        return boxes

    def _clear_path(self, boxes, keep, path, rng, margin=0.15):
        """Move bystanders off the carried path: only the demonstrator's central objects
        come near it (one controlled clearance per pair). ``path`` is ``[T, 2]``."""
        # dense polyline: the frames plus the straight pick → place segment
        fine = np.linspace(0, 1, 8)[:, None]
        pts = np.concatenate([a + fine * (b - a) for a, b in zip(path[:-1], path[1:], strict=True)])
        pts = np.concatenate([pts, path[0] + fine * (path[-1] - path[0])])

        def reach(c, size):
            return np.linalg.norm(pts - c, axis=-1).min() - 0.5 * np.linalg.norm(size[:2])

        half = self._half_extent()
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

    def demonstration(self, boxes, held: int, place, rng):
        """Centres of ``boxes[held]`` over the carried frames, avoiding central objects.

        Returns ``(path[T, 2], lift[T], central)``: the path from its position to
        ``place``, the height above the table per frame and the indices of the boxes
        the demonstrator treated as central (within 0.1 m of the
        straight pick → place line), each passed at its hazard-dependent clearance.
        """
        cfg = self.cfg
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
            d_min = self.clearance(boxes[held].category, box.category, rng)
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

    def episode_frames(self, boxes, held, via, place, rng):
        """Frames of one pick → place: (boxes per frame, held index or −1 per frame, central)."""
        cfg = self.cfg
        # only the "via" object near the straight corridor, then nothing else near the path
        straight = np.stack([boxes[held].center, np.asarray(place, np.float64)])
        self._clear_path(boxes, {held, via}, straight, rng, margin=0.2)
        path, lift, central = self.demonstration(boxes, held, place, rng)
        self._clear_path(boxes, {held, *central}, path, rng)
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

    def recording(self, seed: int, episodes: int = 2) -> tuple[Recording, list[dict]]:
        """One scene, ``episodes`` pick → place demonstrations. Returns the recording and,
        per episode, the simulator's truth (held/central object ids and categories)."""
        rng = np.random.default_rng([self.cfg.seed, seed])
        boxes = self.scene(rng)
        frames, held_ids, truth = [], [], []
        for _ in range(episodes):
            # place beyond another object ("via"), so that the path passes it
            # demonstrations favour hazardous pairs (60 %), where there is one in the scene
            cats = [b.category for b in boxes]
            risky = [
                (i, j)
                for i in range(len(boxes))
                for j in range(len(boxes))
                if i != j and self.hazard[cats[i], cats[j]] > 0
            ]
            want_risky = bool(risky) and rng.uniform() < 0.6
            for _ in range(100):
                if want_risky:
                    held, via = risky[int(rng.integers(len(risky)))]
                else:
                    held, via = (int(i) for i in rng.choice(len(boxes), size=2, replace=False))
                start = boxes[held].center
                place = start + (boxes[via].center - start) * rng.uniform(1.7, 2.3)
                place += rng.normal(scale=0.02, size=2)
                if np.all(np.abs(place) <= self._half_extent()):
                    break
            place = np.clip(place, -self._half_extent(), self._half_extent())
            f, h, central = self.episode_frames(boxes, held, via, place, rng)
            truth.append(
                dict(
                    held=held + 1,
                    central=[c + 1 for c in central],
                    held_category=self.names[boxes[held].category],
                    central_categories=[self.names[boxes[c].category] for c in central],
                )
            )
            frames += f
            held_ids += [x + 1 if x >= 0 else -1 for x in h]
        depth, masks, rgb, feats, grids = [], [], [], [], []
        for fb in frames:
            d, m = self.render(fb, rng)
            of, g = self.frame_features(fb, m, rng)
            depth.append(d), masks.append(m), rgb.append(self.rgb(fb, m, d))
            feats.append(of), grids.append(g)
        categories = (TABLE,) + tuple(self.names[b.category] for b in boxes)
        rec = Recording(
            depth=np.stack(depth),
            masks=np.stack(masks),
            intrinsics=self.cfg.intrinsics,
            object_ids=np.arange(len(categories), dtype=np.int32),
            categories=categories,
            held=np.array(held_ids, np.int32),
            rgb=np.stack(rgb),
            object_features=np.stack(feats),
            feature_grid=np.stack(grids),
        )
        return rec, truth
