"""``jaxrisk prior show``: a risk table (a ratings CSV or a bundle's) read as a person would,
riskiest first, with the pairs ``jaxrisk prior set`` edited named."""

from jaxrisk.cli.help import positive_int


def _lut(args):
    """The risk LUT of ``--ratings`` (its own names) or of ``--bundle`` (default: embedded),
    where it comes from, and the bundle's edit log."""
    if args.ratings:
        from jaxrisk.prior.ratings import read_ratings, risk_lut_from_csv

        rows = read_ratings(args.ratings)
        names = list(dict.fromkeys(n.lower() for _, a, b, _, _ in rows for n in (a, b)))
        return risk_lut_from_csv(args.ratings, names), args.ratings, []
    from jaxrisk.prior.edits import read_edits
    from jaxrisk.storage.bundles import load_bundle
    from jaxrisk.storage.shipped import default_bundle, default_bundle_path

    bundle = load_bundle(args.bundle) if args.bundle else default_bundle()
    log = read_edits(args.bundle or default_bundle_path())
    return bundle.risk_lut, args.bundle or "the embedded default bundle", log


def cmd_show(args) -> int:
    import numpy as np

    from jaxrisk.core.prior import MISSING_PAIR, category_index
    from jaxrisk.prior.edits import latest_edits

    lut, where, log = _lut(args)
    if args.edits:
        return _print_log(log, where, args)
    if not args.held:
        raise ValueError("give --held (or --edits to list the bundle's edited pairs)")
    edited = latest_edits(log)
    i = category_index(lut.names, args.held)
    p, r = np.asarray(lut.p_safe)[i], np.asarray(lut.reason)[i]
    order = sorted(range(len(lut.names)), key=lambda j: (p[j], lut.names[j]))
    explain = None
    if args.why:
        from jaxrisk.prior.grades import explain, load_graded_rules, load_grades, rule_tables

        grades = load_grades()
        rules = load_graded_rules(columns=grades.columns)
        tables = rule_tables(grades, rules)
    print(f"held {lut.names[i]!r}: {len(order)} scene categories from {where}, riskiest first")
    print("rating  P(safe)  scene category                 reason")
    for j in order[: args.limit]:
        why = "(not rated)" if r[j] == MISSING_PAIR else (lut.reasons[r[j]] if r[j] >= 0 else "-")
        line = f"{1 + 4 * p[j]:6.2f}  {p[j]:7.3f}  {lut.names[j]:30.30} {why}"
        if explain is not None:
            why_graded = explain(lut.names[i], lut.names[j], grades, rules, tables)[2]
            line += f"  — graded rule: {why_graded}"
        edit = edited.get((lut.names[i].lower(), lut.names[j].lower()))
        if edit is not None:
            line += f"  — edited: {edit['rule']} [{edit['source']}]"
        print(line)
    return 0


def _print_log(log: list, where: str, args) -> int:
    if args.held:
        log = [e for e in log if e["held"].lower() == args.held.strip().lower()]
    print(f"{len(log)} edited pairs in {where}, oldest first")
    for e in log[-args.limit :] if len(log) > args.limit else log:
        before = "not rated" if e["before"] is None else f"{e['before']:g}"
        print(
            f"{e['applied']}  {e['held']!r} near {e['scene']!r}: {before} → {e['after']:g} "
            f"({e['reason_before'] or '-'} → {e['reason_after'] or '-'}) by {e['rule']} "
            f"[{e['source']}]"
        )
    return 0


def add_parsers(commands) -> None:
    sh = commands.add_parser(
        "show",
        help="scene categories by rating for one held object",
        examples=(
            "jaxrisk prior show --held 'solo cup' --why",
            "jaxrisk prior show --held knife --ratings prior/ratings.csv",
        ),
    )
    sh.add_argument("--held", help="held object, e.g. 'solo cup'")
    sh.add_argument("--bundle", help="bundle whose risk LUT to show (default: embedded)")
    sh.add_argument("--ratings", help="a ratings CSV to show instead of a bundle")
    sh.add_argument("--limit", type=positive_int, default=400, help="rows to print")
    sh.add_argument(
        "--why", action="store_true", help="name the graded offline rule behind each pair"
    )
    sh.add_argument(
        "--edits", action="store_true", help="list the bundle's edited pairs (prior set)"
    )
    sh.set_defaults(func=cmd_show)
