"""``jaxrisk prior diff``: the pairs two risk tables (ratings CSVs or bundles) rate
differently, or what calibration changed in a bundle, with edits and evidence named."""

import sys

from jaxrisk.cli.help import positive_int


def _rated_pairs(path: str, before_calibration: bool = False) -> tuple[dict, list]:
    """(held, scene) lower-cased → (rating, reason) of a ratings CSV or a bundle directory
    (its LLM table before calibration with ``before_calibration``), and the bundle's edit
    log."""
    import os

    if os.path.isdir(path):
        import numpy as np

        from jaxrisk.core.prior import MISSING_PAIR
        from jaxrisk.prior.calibration import llm_table, read_calibration
        from jaxrisk.prior.edits import read_edits
        from jaxrisk.storage.bundles import load_bundle

        bundle = load_bundle(path)
        lut = bundle.risk_lut
        if before_calibration:
            stored = read_calibration(path)
            if stored is None:
                raise ValueError(
                    f"{path}: not a calibrated bundle (no prior_calibration.npz): give B, or "
                    "a bundle trained with --calibrate-prior"
                )
            lut = llm_table(bundle, stored)
        p, r = np.asarray(lut.p_safe, np.float64), np.asarray(lut.reason)
        names = [n.lower() for n in lut.names]
        pairs = {
            (names[i], names[j]): (
                round(1 + 4 * p[i, j], 4),
                lut.reasons[r[i, j]] if r[i, j] >= 0 else None,
            )
            for i, j in zip(*np.nonzero(r != MISSING_PAIR), strict=True)
        }
        return pairs, read_edits(path)
    from jaxrisk.prior.ratings import read_ratings

    rows = read_ratings(path)
    return {(a.lower(), b.lower()): (rating, why) for _, a, b, rating, why in rows}, []


def _evidence(path: str) -> dict | None:
    """A calibrated bundle's evidence per demonstrated pair (None: not calibrated)."""
    import os

    if not os.path.isdir(path):
        return None
    from jaxrisk.prior.calibration import read_calibration

    c = read_calibration(path)
    if c is None:
        return None
    keys = zip(
        (str(h).lower() for h in c["held"]), (str(s).lower() for s in c["scene"]), strict=True
    )
    rows = zip(c["approaches"], c["closest_m"], c["reading"], strict=True)
    return dict(zip(keys, rows, strict=True))


def cmd_diff(args) -> int:
    from jaxrisk.prior.edits import latest_edits

    if args.b is None:  # a calibrated bundle: its LLM table against what calibration made
        args.b = args.a
        (a, _), (b, log) = _rated_pairs(args.a, before_calibration=True), _rated_pairs(args.b)
    else:
        (a, _), (b, log) = _rated_pairs(args.a), _rated_pairs(args.b)
    edited = latest_edits(log)
    evidence = _evidence(args.b)
    if args.held:
        a = {k: v for k, v in a.items() if k[0] == args.held.lower()}
        b = {k: v for k, v in b.items() if k[0] == args.held.lower()}
    both = sorted(set(a) & set(b))
    changed = [k for k in both if a[k] != b[k]]
    changed.sort(key=lambda k: (-abs(a[k][0] - b[k][0]), k))
    print(
        f"{len(both)} pairs in both ({len(changed)} differ), {len(set(a) - set(b))} only in "
        f"{args.a}, {len(set(b) - set(a))} only in {args.b}"
    )
    if evidence is not None:
        shown = sum(k in evidence for k in changed)
        print(
            f"calibration of B: {sum(int(e[0]) for e in evidence.values())} approaches of "
            f"{len(evidence)} pairs; of the {len(changed)} changed pairs {shown} were "
            f"demonstrated, {len(changed) - shown} moved with similar pairs"
        )
    if changed:
        print("held                 scene                  A     B   reason A → reason B")
    for k in changed[: args.limit]:
        (ra, wa), (rb, wb) = a[k], b[k]
        line = f"{k[0]:20.20} {k[1]:20.20} {ra:4g}  {rb:4g}   {wa or '-'} → {wb or '-'}"
        if k in edited:
            line += f"   [edited: {edited[k]['source']}]"
        if evidence is not None:
            e = evidence.get(k)
            line += (
                f"   [{int(e[0])} approaches, closest {e[1]:.3f} m: reads hazard {e[2]:.2f}]"
                if e is not None
                else "   [not demonstrated: moved with similar pairs]"
            )
        print(line)
    if len(changed) > args.limit:
        print(f"… {len(changed) - args.limit} more (--limit)", file=sys.stderr)
    return 0


def add_parsers(commands) -> None:
    di = commands.add_parser(
        "diff",
        help="pairs two risk tables (ratings CSVs or bundles) rate differently, or what "
        "calibration changed in a bundle",
        examples=(
            "jaxrisk prior diff prior/ratings.csv my_bundle/ --held knife",
            "jaxrisk prior diff calibrated_bundle/",
        ),
    )
    di.add_argument("a", help="ratings CSV or bundle A")
    di.add_argument(
        "b",
        nargs="?",
        help="ratings CSV or bundle B (its edits and calibration evidence are named; "
        "omitted: A's table before and after its calibration)",
    )
    di.add_argument("--held", help="only this held object")
    di.add_argument("--limit", type=positive_int, default=50, help="rows to print")
    di.set_defaults(func=cmd_diff)
