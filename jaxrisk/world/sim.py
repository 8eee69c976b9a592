"""A synthetic tabletop world with a known hazard ground truth.

Boxes of the paper's categories stand on a table seen top-down by a pinhole camera; depth
and instance masks are ray-cast (top faces), and every object gets "DINO-like" features:

    φ = unit(A·grades(category)/3 + σ_c · z_category + σ_v · z_view)

so categories with similar hazard degrees have similar features (A: random attribute
directions; z_category fixed per category, z_view fresh per frame). A careful
demonstrator picks an object, carries it from pick to place past *central* objects and
keeps, at its closest approach, a 3-D clearance

    d_min = 0.08 m + 0.28 m · hazard(held, central) + 0.02 m · N(0, 1),

with hazard = (5 − rating) / 4 from the demonstrator's own ratings: by default a person's
own table that disagrees with the graded offline prior every bundle starts from
(:mod:`jaxrisk.world.own_table`; ``demonstrator="prior"``: the graded table itself,
:mod:`jaxrisk.prior.grades`). That hazard is the ground truth a learned likelihood must
recover (:mod:`jaxrisk.world.demonstrator`); it reaches a bundle only through recordings.
Everything is deterministic given a seed.
"""

from dataclasses import dataclass, field

import numpy as np

from jaxrisk.core.geometry import back_project
from jaxrisk.core.prior import RiskLUT, category_index
from jaxrisk.prior.grades import graded_risk_lut, load_grades
from jaxrisk.world.own_table import DEMONSTRATORS, own_ratings, table_ratings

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
    # categories the shipped tables do not list: (name, a category whose hazard degrees
    # it has), each with a random feature signature that reveals nothing of them (an
    # object that does not look like what it is); they appear only where asked for
    novel: tuple[tuple[str, str], ...] = ()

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
    """Categories, their features and the ground-truth hazard between any two.

    Attributes:
        cfg: camera, features, the demonstrator's settings, the seed.
        demonstrator: whose hazard table the demonstrator follows: ``"own"`` (the default:
            a person's own, :mod:`jaxrisk.world.own_table`), ``"prior"`` (the graded offline
            table every bundle's prior is) or a :class:`~jaxrisk.core.prior.RiskLUT` of your
            own (pairs it does not rate keep the graded rating).
        prior: the graded offline risk LUT (what a language model would answer).
        hazard: ``[q, q]`` the demonstrator's hazard (held, scene) = (5 − rating) / 4: the
            truth, read only by the demonstrator, the raters and the oracle.
    """

    cfg: WorldConfig = field(default_factory=WorldConfig)
    demonstrator: str | RiskLUT = "own"

    def __post_init__(self):
        if not isinstance(self.demonstrator, RiskLUT) and self.demonstrator not in DEMONSTRATORS:
            raise ValueError(
                f"demonstrator must be one of {DEMONSTRATORS} or a RiskLUT, got "
                f"{self.demonstrator!r}"
            )
        grades = load_grades()
        self.names = grades.names
        self._support = grades.columns.index("support")  # support surfaces are never moved
        self.attributes = grades.values.astype(np.float32) / 3.0  # degrees 0–3 → 0–1
        self.prior = graded_risk_lut(grades)
        rng = np.random.default_rng(self.cfg.seed)
        c = self.cfg.features
        directions = rng.normal(size=(self.attributes.shape[1], c)) / np.sqrt(c)
        offsets = rng.normal(size=(len(self.names), c)) / np.sqrt(c)
        self.signature = self.attributes @ directions + self.cfg.category_noise * offsets
        self.table = self.names.index(TABLE)
        self.shipped = len(self.names)  # categories below this id are the shipped ones
        if self.cfg.novel:
            grades = self._add_novel(grades)
        rating = 1.0 + 4.0 * np.asarray(self.prior.p_safe, np.float64)
        if isinstance(self.demonstrator, RiskLUT):
            rating = table_ratings(self.demonstrator, self.names, rating)
        elif self.demonstrator == "own":
            rating = own_ratings(grades, rating, self.cfg.seed, self.shipped)
        self.hazard = (5.0 - rating) / 4.0  # [q, q]

    def _add_novel(self, grades):
        from jaxrisk.prior.grades import CategoryGrades

        names, values = list(self.names), [grades.values]
        for name, like in self.cfg.novel:
            if name.lower() in {n.lower() for n in names}:
                raise ValueError(f"WorldConfig.novel: {name!r} is a category already")
            names.append(name)
            try:
                values.append(grades.values[[category_index(grades.names, like)]])
            except ValueError as err:
                raise ValueError(f"WorldConfig.novel: {name!r} is like {err}") from None
        grades = CategoryGrades(tuple(names), grades.columns, np.concatenate(values))
        self.names = grades.names
        self.attributes = grades.values.astype(np.float32) / 3.0
        self.prior = graded_risk_lut(grades)
        rng = np.random.default_rng([self.cfg.seed, 1729])  # the shipped draws stay as they were
        fresh = rng.normal(size=(len(self.cfg.novel), self.cfg.features))
        scale = np.linalg.norm(self.signature, axis=1).mean()
        fresh *= scale / np.linalg.norm(fresh, axis=1, keepdims=True)
        self.signature = np.concatenate([self.signature, fresh])
        return grades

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
        rays = back_project(np.ones((cfg.height, cfg.width)), cfg.intrinsics)  # at z = 1
        rx, ry = rays[..., 0], rays[..., 1]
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

    def random_box(self, category, center, rng) -> Box:
        size = np.array([rng.uniform(0.04, 0.07), rng.uniform(0.04, 0.07), rng.uniform(0.03, 0.12)])
        return Box(int(category), np.asarray(center, np.float64), size)

    def half_extent(self) -> np.ndarray:
        cfg = self.cfg
        return 0.4 * np.array([cfg.width, cfg.height]) / cfg.focal * cfg.camera_height

    def scene(self, rng, categories=None) -> list[Box]:
        """Boxes on the free table area, not overlapping."""
        cfg = self.cfg
        half_w, half_h = self.half_extent()
        movable = [i for i in range(self.shipped) if not self.attributes[i, self._support]]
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
            boxes.append(self.random_box(cat, c, rng))
        return boxes
