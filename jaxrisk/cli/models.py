"""What ``jaxrisk score`` builds from its options: the bundle, the backbone scorer, held objects."""

import time

import numpy as np

from jaxrisk.cli.logs import log


def bundle_from_args(path: str | None):
    """The bundle at ``path``, else the embedded default."""
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.storage.shipped import default_bundle

    return load_bundle(path) if path else default_bundle()


def config_from_args(args, images: bool | None = None):
    """The ScoreConfig of the options, with the bundle's own prior settings where it has them."""
    from jaxrisk.core.config import ScoreConfig
    from jaxrisk.core.prior import PriorConfig
    from jaxrisk.storage.bundles import bundle_prior

    prior = (bundle_prior(args.bundle) if args.bundle else None) or PriorConfig()
    images = args.images if images is None else images
    return ScoreConfig(
        distance=args.distance,
        outputs="images" if images else "values",
        prior=prior,
        matmul_dtype=args.matmul_dtype,
        risk=args.risk,
        kappa=args.kappa,
    )


def held_from_args(args, rgbd):
    """Held objects: reference images (masks given or automatic), else category names."""
    from jaxrisk.core.inputs import held_objects
    from jaxrisk.readers.observation import auto_mask, read_image, read_mask

    if args.held_mask and len(args.held_image) != len(args.held_mask):
        raise ValueError(
            "give one --held-mask per --held-image, or none (automatic masks on a uniform "
            "background)"
        )
    if not args.held_image:
        return held_objects(rgbd.scorer.bundle, names=args.held or ["solo cup"])
    images = np.stack([read_image(p) for p in args.held_image])
    if args.held_mask:
        masks = np.stack([read_mask(p) for p in args.held_mask])
    else:
        masks = np.stack([auto_mask(p) for p in args.held_image])
    if args.held is not None and len(args.held) != len(images):
        raise ValueError("give one --held name per --held-image, or none")
    features = rgbd.reference_features(images, masks)
    return held_objects(rgbd.scorer.bundle, args.held, features, rgbd.scorer.config.prior)


def rgbd_from_args(args, images: bool | None = None):
    """The backbone (loaded and described on stderr) and bundle as an RGBDScorer."""
    from jaxrisk.backbone.dense import DenseConfig
    from jaxrisk.backbone.model import DINOv3
    from jaxrisk.backbone.rgbd import RGBDScorer
    from jaxrisk.core.nn import parameter_count

    start = time.perf_counter()
    backbone = DINOv3.from_pretrained(args.backbone)
    log().info(
        f"backbone {args.backbone}: c = {backbone.config.hidden_size}, "
        f"{backbone.config.num_hidden_layers} layers, {parameter_count(backbone):,} parameters "
        f"(loaded in {time.perf_counter() - start:.1f} s)",
    )
    cfg = config_from_args(args, images)
    dense = DenseConfig(target_height=args.height, stride=args.stride)  # cfg's matmul dtype
    return RGBDScorer(backbone, bundle_from_args(args.bundle), cfg, dense)


def grid_scorer_from_args(args, images: bool | None = None):
    """The bundle as a :class:`jaxrisk.jobs.stream.GridScorer`: recordings scored on their
    own feature grids (no backbone)."""
    from jaxrisk.core.scorer import Scorer
    from jaxrisk.jobs.stream import GridScorer

    return GridScorer(Scorer(bundle_from_args(args.bundle), config_from_args(args, images)))
