"""Every learner on the same first N demonstrations: a bundle and the learned policies.

``jaxrisk evaluate --demonstrations N`` (and ``--curve``) trains the risk field's bundle,
the structured behaviour-cloned policy and the flow-matching policy on the same carries —
the world's first N, two per recording, in order — and holds out the same 10 % of them
for early stopping (:func:`~jaxrisk.evaluate.policy.validation_demonstrations`). Their
budgets scale with N by one rule (:func:`budgets`): the epochs each uses at 3,600
carries, times 3,600 / N up to 20×, and a patience of the same share of them for all, so
none gets more tuning than another. The bundle's prior is the graded offline table (what
a language model would answer), its object LUT built from the same recordings' views.

With ``unseen``, a fixed, seeded fifth of the movable categories
(:func:`unseen_categories`) appears in no training demonstration: a recording whose
scene holds one is skipped, so the bundle knows those categories only through their
features and the prior, the policy only through their features.

Trained learners are cached by content (:func:`learners_key`: the world, the demonstrator,
N, the unseen share, both budgets, the camera): a rerun with the same settings loads them.
"""

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass

import numpy as np
from flax import nnx, serialization

from jaxrisk.core.budget import check_budget
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.evaluate.flow_policy import FlowPolicy, FlowPolicyConfig
from jaxrisk.evaluate.policy import Policy, PolicyConfig, validation_demonstrations
from jaxrisk.evaluate.scenes import evaluation_rng, movable
from jaxrisk.evaluate.trajectory_protocol import train_policies
from jaxrisk.storage.bundles import load_bundle, save_bundle
from jaxrisk.storage.shipped import DEFAULT_RECORDINGS
from jaxrisk.train.fit import TrainConfig
from jaxrisk.train.pipeline import world_bundle
from jaxrisk.world.demonstrator import demonstrated
from jaxrisk.world.sim import World
from jaxrisk.writers.atomic import atomic_directory, json_ready, write_atomic, write_json

REFERENCE = 2 * DEFAULT_RECORDINGS  # 3,600 carries: the embedded default's
MOST_SCALE = 20  # the budgets grow as 3,600 / N up to this factor
UNSEEN_SHARE = 0.2
CACHE_VERSION = 1
MARKER = "learners.json"
DEMONSTRATION_BYTES = 16384  # held per carry while training: ~10 pair rows of two features
# and targets, the policies' inputs (8 objects × 2 features) and paths, with copies


def unseen_categories(world: World) -> np.ndarray:
    """The fixed, seeded fifth of the movable categories no training demonstration shows
    under ``unseen`` (sorted ids)."""
    ids = movable(world)
    order = evaluation_rng(world.cfg.seed, 13).permutation(len(ids))
    return np.sort(ids[order[: round(UNSEEN_SHARE * len(ids))]])


def training_recordings(world: World, demonstrations: int, unseen: bool = False) -> list[int]:
    """The recordings holding the world's first ``demonstrations`` carries (two each): ids
    ``0, 1, …``, skipping — with ``unseen`` — every scene holding an unseen category."""
    if isinstance(demonstrations, bool) or not isinstance(demonstrations, int):
        raise TypeError(f"demonstrations must be an int, got {demonstrations!r}")
    if demonstrations < 2:
        raise ValueError(f"demonstrations must be ≥ 2 (one recording), got {demonstrations}")
    need = math.ceil(demonstrations / 2)
    hidden = set(unseen_categories(world).tolist()) if unseen else set()
    out, r = [], 0
    while len(out) < need:
        if not hidden or not any(b.category in hidden for b in demonstrated(world, r)[1]):
            out.append(r)
        r += 1
    return out


def budgets(
    demonstrations: int, policy: PolicyConfig, bundle_epochs: int = 150,
    flow: FlowPolicyConfig = FlowPolicyConfig(),
) -> tuple[TrainConfig, PolicyConfig, FlowPolicyConfig]:  # fmt: skip
    """Every learner's budget for ``demonstrations`` carries: each one's epochs at 3,600
    carries (``bundle_epochs`` with :meth:`TrainConfig.synthetic`'s other settings, the
    policies' own) times min(3,600 / N, 20) (at least ×1), and a patience of the same share
    of those epochs (the structured policy's patience / epochs; None: none for any)."""
    scale = min(max(1.0, REFERENCE / demonstrations), MOST_SCALE)
    share = None if policy.patience is None else policy.patience / policy.epochs
    base = dataclasses.replace(TrainConfig.synthetic(), epochs=bundle_epochs)
    out = []
    for cfg in (base, policy, flow):
        epochs = math.ceil(cfg.epochs * scale)
        patience = None if share is None else max(1, math.ceil(share * epochs))
        out.append(dataclasses.replace(cfg, epochs=epochs, patience=patience))
    return tuple(out)


def check_learners_budget(demonstrations: int, features: int) -> None:
    """Refuse, before any work, learners whose training data would exceed the memory
    budget (:mod:`jaxrisk.core.budget`)."""
    check_budget(
        f"{demonstrations:,} demonstrations",
        demonstrations * DEMONSTRATION_BYTES * max(1, features // 64),
        "fewer demonstrations",
    )


def learners_key(
    world: World, demonstrations: int, unseen: bool, bundle: TrainConfig, policy: PolicyConfig,
    flow: FlowPolicyConfig, camera: World,
) -> str:  # fmt: skip
    """The cache key: a hash of everything the two learners are a function of."""
    who = world.demonstrator
    if not isinstance(who, str):
        who = hashlib.sha256(np.asarray(world.hazard, np.float64).tobytes()).hexdigest()
    content = dict(
        version=CACHE_VERSION,
        world=dataclasses.asdict(world.cfg),
        camera=dataclasses.asdict(camera.cfg),
        demonstrator=who,
        demonstrations=demonstrations,
        unseen=bool(unseen),
        bundle=dataclasses.asdict(bundle),
        policy=dataclasses.asdict(policy),
        flow=dataclasses.asdict(flow),
    )
    text = json.dumps(content, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass
class Learners:
    """The learners of one N: the ``bundle``, the ``policies`` (``dict(policy=(model,
    report), flow=(model, report))``, as the trajectory protocol takes them) and what
    training did."""

    bundle: ModelBundle
    policies: dict
    report: dict


def train_learners(
    world: World,
    demonstrations: int,
    *,
    camera: World,
    policy: PolicyConfig = PolicyConfig(),
    flow: FlowPolicyConfig = FlowPolicyConfig(),
    bundle_epochs: int = 150,
    unseen: bool = False,
    cache: str | os.PathLike | None = None,
    progress: bool = True,
) -> Learners:
    """Train (or load from ``cache``) the bundle and the policy on the world's first
    ``demonstrations`` carries; the policy sees each scene through ``camera``.

    Args:
        policy, flow, bundle_epochs: the policies' settings and the bundle's epochs at
            3,600 carries (:func:`budgets` scales them all).
        unseen: leave out every recording showing an :func:`unseen_categories` category.
        cache: a folder of trained learners by content (None: train, keep nothing).
    """
    check_learners_budget(demonstrations, world.cfg.features)
    bundle_cfg, policy_cfg, flow_cfg = budgets(demonstrations, policy, bundle_epochs, flow)
    key = learners_key(world, demonstrations, unseen, bundle_cfg, policy_cfg, flow_cfg, camera)
    folder = None if cache is None else os.path.join(os.fspath(cache), key)
    if folder is not None and os.path.isfile(os.path.join(folder, MARKER)):
        return _load(folder, world, policy_cfg, flow_cfg)
    recordings = training_recordings(world, demonstrations, unseen)
    validation = validation_demonstrations(demonstrations, world.cfg.seed)
    bundle, bundle_report = world_bundle(
        world,
        recordings,
        demonstrations=demonstrations,
        validation=validation,
        train_cfg=bundle_cfg,
        progress=progress,
    )
    policies = train_policies(
        world,
        camera,
        recordings,
        policy_cfg,
        flow_cfg,
        demonstrations=demonstrations,
        validation=validation,
        progress=progress,
    )
    report = dict(
        key=key,
        demonstrations=demonstrations,
        recordings=len(recordings),
        last_recording=recordings[-1],
        unseen=bool(unseen),
        unseen_categories=[world.names[c] for c in unseen_categories(world)] if unseen else [],
        bundle=bundle_report,
        policy=policies["policy"][1],
        flow=policies["flow"][1],
    )
    if folder is not None:
        with atomic_directory(folder, marker=MARKER, what="learners", option="cache") as tmp:
            save_bundle(os.path.join(tmp, "bundle"), bundle)
            for name, (model, _) in policies.items():
                state = serialization.msgpack_serialize(nnx.to_pure_dict(nnx.state(model)))
                write_atomic(os.path.join(tmp, f"{name}.msgpack"), state)
            write_json(os.path.join(tmp, MARKER), json_ready(report))
    return Learners(bundle, policies, dict(report, cached=False))


def _load(folder: str, world: World, policy: PolicyConfig, flow: FlowPolicyConfig) -> Learners:
    with open(os.path.join(folder, MARKER), encoding="utf-8") as f:
        report = json.load(f)
    policies = {}
    for name, model in (
        ("policy", Policy(policy, world.cfg.features, rngs=nnx.Rngs(policy.seed))),
        ("flow", FlowPolicy(flow, world.cfg.features, rngs=nnx.Rngs(flow.seed))),
    ):
        state = nnx.state(model)
        with open(os.path.join(folder, f"{name}.msgpack"), "rb") as f:
            nnx.replace_by_pure_dict(state, serialization.msgpack_restore(f.read()))
        nnx.update(model, state)
        policies[name] = (model, report[name])
    bundle = load_bundle(os.path.join(folder, "bundle"))
    return Learners(bundle, policies, dict(report, cached=True))
