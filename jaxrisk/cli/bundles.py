"""``jaxrisk bundle import-original`` and ``jaxrisk bundle info``."""

IMPORT_EXAMPLE = """example:
  jaxrisk bundle import-original --checkpoint best.pt --lut-model lut_model/ --out B
  jaxrisk score --backbone facebook/dinov3-vitl16-pretrain-lvd1689m --bundle B ...

The bundle keeps their tau and temperature (scoring with it uses them) and their reason
colours for legends.
"""


def cmd_import_original(args) -> int:
    from jaxrisk.io.bundles import save_bundle
    from jaxrisk.io.original import import_original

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
    from jaxrisk.io.bundles import read_meta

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
    return 0


def add_parsers(sub) -> None:
    bp = sub.add_parser("bundle", help="import the original authors' model; inspect bundles")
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
    info = commands.add_parser("info", help="print a bundle's configuration and contents")
    info.add_argument("bundle", help="bundle directory")
    info.set_defaults(func=cmd_info)
