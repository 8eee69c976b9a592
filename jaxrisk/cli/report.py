"""``jaxrisk report``: (re)write ``report.html`` of a dataset job or an evaluation folder."""

import os


def cmd_report(args) -> int:
    from jaxrisk.evaluate.report_page import write_evaluation_report
    from jaxrisk.jobs.folder import MARKER
    from jaxrisk.jobs.report_page import write_job_report

    folder = args.folder
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"no folder {folder!r}")
    if os.path.isfile(os.path.join(folder, MARKER)):
        if not os.path.isfile(os.path.join(folder, "merged", "summary.json")):
            raise ValueError(
                f"{folder!r} is a batch job without merged/ yet: rerun the job to finish it"
            )
        path = write_job_report(folder)
    elif os.path.isfile(os.path.join(folder, "summary.json")) and os.path.isfile(
        os.path.join(folder, "report.md")
    ):
        path = write_evaluation_report(folder)
    else:
        raise ValueError(
            f"{folder!r} is neither a jaxrisk batch job folder ({MARKER}) nor a jaxrisk "
            "evaluate output (summary.json, report.md)"
        )
    print(f"wrote {path}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "report",
        help="write report.html of a batch job folder or an evaluate output",
        description="Write the self-contained report.html (no network needed to view it) of "
        "a jaxrisk batch job folder or a jaxrisk evaluate output; both commands write it "
        "themselves at the end, this rebuilds it (e.g. for a folder made before).",
        examples=("jaxrisk report scores/", "jaxrisk report eval/"),
    )
    p.add_argument("folder", help="the job folder or evaluation output")
    p.set_defaults(func=cmd_report)
