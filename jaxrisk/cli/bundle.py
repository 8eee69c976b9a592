"""``jaxrisk bundle import-original | info | set-prior``."""

import os

from jaxrisk.cli.options import add_ratings_options

IMPORT_EXAMPLE = """examples:
  jaxrisk bundle import-original --checkpoint best.pt --lut-model lut_model/ --out B
  jaxrisk score --backbone facebook/dinov3-vitl16-pretrain-lvd1689m --bundle B ...

The bundle keeps their tau and temperature (scoring with it uses them) and their reason
colours for legends.
"""


def _refuse_existing_out(out: str, overwrite: bool) -> None:
    """The CLI's wording of save_bundle's refusal, before any work."""
    from jaxrisk.storage.shipped import refuse_embedded

    refuse_embedded(out)
    if os.path.lexists(out) and not overwrite:
        raise FileExistsError(f"--out {out!r} exists; pass --overwrite to replace it")


def cmd_import_original(args) -> int:
    from jaxrisk.storage.bundles import save_bundle
    from jaxrisk.storage.original import import_original

    _refuse_existing_out(args.out, args.overwrite)
    bundle, prior, report = import_original(
        args.checkpoint, args.lut_model, heads=args.heads, max_distance=args.max_distance
    )
    save_bundle(args.out, bundle, overwrite=args.overwrite, prior=prior)
    cfg = bundle.config
    print(
        f"likelihood: c = {cfg.features}, {cfg.layers} layers, {cfg.heads} heads, "
        f"D = {cfg.max_distance} m\n"
        f"object LUT: {report['categories']} categories, {report['prototypes']} prototypes\n"
        f"risk LUT:   {report['pairs']} pairs ({report['skipped']} skipped: unknown ids), "
        f"{report['reasons']} reasons, symmetric={report['symmetric']}\n"
        f"prior:      tau = {report['tau']}, temperature = {report['temperature']}\n"
        f"wrote {args.out}"
    )
    return 0


def cmd_info(args) -> int:
    from jaxrisk.storage.bundles import load_bundle, read_meta

    load_bundle(args.bundle)  # every check a load makes: seal, checksums, shapes, values
    meta = read_meta(args.bundle)
    cfg = meta["likelihood"]
    print(f"bundle {args.bundle}")
    print("  likelihood: " + ", ".join(f"{k} = {v}" for k, v in cfg.items()))
    print(f"  categories: {len(meta['categories'])}, centroids: {meta['centroids']}")
    print(
        f"  reasons:    {len(meta['reasons'])}"
        + (" (own colours)" if meta.get("reason_palette") else "")
    )
    if meta.get("prior"):
        print("  prior:      " + ", ".join(f"{k} = {v}" for k, v in meta["prior"].items()))
    if meta.get("training"):
        print(f"  training:   {', '.join(sorted(meta['training']))}")
        steps = meta["training"].get("adaptations") or []
        if steps:
            added = sorted({c for s in steps for c in s.get("categories_added", [])})
            print(
                f"  adapted:    {len(steps)} time(s), "
                f"{sum(s.get('recordings', 0) for s in steps)} recordings"
                + (f", categories added: {', '.join(added)}" if added else "")
            )
    extras = {
        "replay.npz": "replay sample (jaxrisk adapt)",
        "prior_edits.json": "prior edit log (jaxrisk prior set)",
    }
    for name, what in extras.items():
        if os.path.exists(os.path.join(args.bundle, name)):
            print(f"  {what}: {name}")
    print(f"  format:     {meta['format']}, {len(meta.get('checksums', {}))} files verified")
    return 0


def cmd_set_prior(args) -> int:
    from jaxrisk.storage.bundles import bundle_prior, extra_files, load_bundle, save_bundle
    from jaxrisk.train.luts import risk_lut_from_csv
    from jaxrisk.world.rule_files import EDITS_FILE

    same = os.path.realpath(args.out) == os.path.realpath(args.bundle)
    _refuse_existing_out(args.out, args.overwrite or same)
    bundle = load_bundle(args.bundle)
    lut = risk_lut_from_csv(
        args.ratings,
        bundle.categories,
        held=args.ratings_held,
        unknown=args.unknown,
        duplicates=args.ratings_duplicates,
    )
    rated = int((lut.reason != -2).sum())
    new = bundle.with_risk_lut(lut)  # the network(s), object LUT and record kept
    # e.g. train_report.json travels with the bundle; the old table's edit log does not
    extra = extra_files(args.bundle, drop=(EDITS_FILE,))
    save_bundle(
        args.out,
        new,
        overwrite=args.overwrite or same,
        prior=bundle_prior(args.bundle),
        files=extra,
    )
    q = len(bundle.categories)
    print(
        f"risk LUT from {args.ratings}: {rated} of {q * q} pairs rated, {len(lut.reasons)} "
        f"reasons; likelihood and object LUT kept; wrote {args.out}"
    )
    return 0


def add_parser(sub) -> None:
    bp = sub.add_parser(
        "bundle",
        help="import the original authors' model; inspect bundles",
        examples=(
            "jaxrisk bundle import-original --checkpoint best.pt --lut-model lut_model/ --out B",
            "jaxrisk bundle info B",
            "jaxrisk bundle set-prior --bundle B --ratings ratings.csv --out B2",
        ),
    )
    commands = bp.add_subparsers(dest="bundle_command", required=True, metavar="COMMAND")
    im = commands.add_parser(
        "import-original",
        help="the original likelihood checkpoint + lut_model/ → one bundle",
        epilog=IMPORT_EXAMPLE,
    )
    im.add_argument("--checkpoint", required=True, help="their torch checkpoint (best.pt)")
    im.add_argument(
        "--lut-model",
        required=True,
        metavar="DIR",
        help="their lut_model/ (object_lut/, pair_lut/, config.json)",
    )
    im.add_argument("--out", required=True, help="bundle directory to write")
    im.add_argument(
        "--heads",
        type=int,
        default=None,
        help="attention heads (default: from the checkpoint, else 8)",
    )
    im.add_argument(
        "--max-distance",
        type=float,
        default=None,
        help="D in metres (default: from the checkpoint, else 0.5)",
    )
    im.add_argument("--overwrite", action="store_true", help="replace an existing bundle")
    im.set_defaults(func=cmd_import_original)
    info = commands.add_parser(
        "info",
        help="print a bundle's configuration and contents",
        examples=("jaxrisk bundle info my_bundle/",),
    )
    info.add_argument("bundle", help="bundle directory")
    info.set_defaults(func=cmd_info)
    sp = commands.add_parser(
        "set-prior",
        help="swap a bundle's risk LUT for a ratings CSV, without retraining",
        examples=("jaxrisk bundle set-prior --bundle B --ratings prior/ratings.csv --out B2",),
        description="Swap a bundle's risk LUT (the semantic prior) for a ratings CSV; the "
        "likelihood and the object LUT are kept: rules and categories' ratings change on "
        "the fly, as the paper promises.",
    )
    sp.add_argument("--bundle", required=True, help="bundle to start from")
    sp.add_argument("--ratings", required=True, help="ratings CSV (e.g. from jaxrisk prior build)")
    add_ratings_options(sp)
    sp.add_argument(
        "--unknown",
        choices=("error", "skip"),
        default="error",
        help="rows naming a category the bundle does not know",
    )
    sp.add_argument("--out", required=True, help="bundle to write (may be --bundle itself)")
    sp.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    sp.set_defaults(func=cmd_set_prior)
