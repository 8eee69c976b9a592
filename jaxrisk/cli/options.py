"""Options shared by several commands: the models, held objects, how recordings are read,
which pictures are written and how a ratings table is read."""

from jaxrisk.cli.help import non_negative_float, positive_float, positive_int

D = " (default: %(default)s)"


def add_model_options(p, *, backbone_required: bool = False) -> None:
    """``--bundle``, ``--held``, ``--distance``, the backbone and held reference images."""
    p.add_argument("--bundle", help="model bundle directory (default: the embedded one)")
    p.add_argument(
        "--held",
        action="append",
        default=None,
        metavar="NAME",
        help="held object category (repeatable; default: solo cup)",
    )
    p.add_argument(
        "--distance",
        choices=("euclidean", "depth"),
        default="euclidean",
        help="euclidean: from the held object's position (needs it per frame); "
        "depth: camera at the held object, d = z" + D,
    )
    p.add_argument(
        "--backbone",
        required=backbone_required,
        metavar="DIR_OR_HUB_ID",
        help="DINOv3 ViT checkpoint (save_pretrained directory or hub id)",
    )
    p.add_argument(
        "--held-image",
        action="append",
        default=[],
        metavar="PNG",
        help="reference image of a held object (repeatable; with --held-mask)",
    )
    p.add_argument(
        "--held-mask",
        action="append",
        default=[],
        metavar="PNG",
        help="mask image (non-zero = object) for each --held-image (default: automatic, on a "
        "uniform background or from a PNG's alpha)",
    )
    p.add_argument(
        "--height",
        type=positive_int,
        default=None,
        help="network input height (default: the frames')",
    )
    p.add_argument(
        "--stride",
        type=int,
        default=None,
        help="feature stride: 16 (default), 8 or 4 (shift trick)",
    )
    add_matmul_option(p)
    add_risk_options(p)


def add_ratings_options(p) -> None:
    """``--ratings-held`` and ``--ratings-duplicates``: how a ratings CSV is read."""
    p.add_argument(
        "--ratings-held",
        choices=("object_a", "object_b"),
        default="object_a",
        help="the ratings column naming the held object: object_a (jaxrisk) or object_b "
        "(the original authors' CSV)" + D,
    )
    p.add_argument(
        "--ratings-duplicates",
        choices=("error", "last", "mean", "first", "max"),
        default=None,
        help="a pair rated more than once: error, last (a later row wins) or the original "
        "authors' mean / first / max, both orders pooled (default: mean with "
        "--ratings-held object_b, the authors' files; else error)",
    )


def add_risk_options(p) -> None:
    """``--risk`` and ``--kappa``: the single network, or an ensemble's mean or bound."""
    p.add_argument(
        "--risk",
        choices=("single", "mean", "upper"),
        default="single",
        help="single: the bundle's network (the paper); mean / upper: an ensemble bundle's "
        "(jaxrisk train --ensemble K) mean control values, or the mean moved --kappa "
        "standard deviations towards danger (risk-averse)" + D,
    )
    p.add_argument(
        "--kappa",
        type=non_negative_float,
        default=1.0,
        help="κ of --risk upper" + D,
    )


def add_matmul_option(p) -> None:
    """``--matmul-dtype``: the one switch for both networks' matmul inputs."""
    p.add_argument(
        "--matmul-dtype",
        choices=("float32", "bfloat16"),
        default="float32",
        help="matmul inputs of the backbone and the likelihood network (bfloat16: ~2-4x "
        "faster on CPUs with AMX/AVX-512-BF16, approximate; emulated and slower elsewhere, "
        "with a warning; docs/scoring.md: 'float32 or bfloat16')" + D,
    )


def add_reading_options(rec, chunk: bool = True) -> None:
    """``--chunk`` (frames per compiled call, if ``chunk``), ``--intrinsics``,
    ``--depth-scale``, ``--fps``, ``--tolerance``, topics."""
    if chunk:
        rec.add_argument(
            "--chunk", type=positive_int, default=16, help="frames per compiled call" + D
        )
    rec.add_argument(
        "--intrinsics",
        metavar="JSON_OR_FX,FY,CX,CY",
        help="camera intrinsics overriding the recording's",
    )
    rec.add_argument(
        "--depth-scale",
        type=positive_float,
        default=None,
        metavar="M_PER_UNIT",
        help="metres per stored depth unit (default: per kind, e.g. 0.001 for "
        "16-bit PNG, 1/5000 for TUM)",
    )
    rec.add_argument(
        "--fps",
        type=positive_float,
        default=None,
        help="frame rate for time stamps where the recording has none",
    )
    rec.add_argument(
        "--tolerance",
        type=non_negative_float,
        default=0.02,
        metavar="S",
        help="colour/depth pairing tolerance in seconds" + D,
    )
    for name, what in (("rgb", "colour"), ("depth", "depth"), ("info", "CameraInfo")):
        rec.add_argument(
            f"--{name}-topic",
            metavar="TOPIC",
            help=f"ROS 2 bag {what} topic (default: found by type)",
        )


def add_picture_options(out) -> None:
    """``--pictures``, ``--every``, ``--video``, ``--ply``."""
    out.add_argument(
        "--pictures",
        action="store_true",
        help="per frame and held object: risk with colour bar, overlay, reason and category "
        "PNGs with legends",
    )
    out.add_argument(
        "--every",
        type=positive_int,
        default=1,
        metavar="N",
        help="pictures of every N-th frame" + D,
    )
    out.add_argument(
        "--video", action="store_true", help="an MP4 of the overlay per recording and held object"
    )
    out.add_argument(
        "--ply",
        type=int,
        action="append",
        default=[],
        metavar="FRAME",
        help="a PLY point cloud with per-point risk of this frame number (repeatable)",
    )


def add_source_options(p, per: str, chunk: bool = True) -> None:
    """How recordings are read and where their held object is: the reading options,
    ``--depth``, ``--held-trajectory``, ``--held-masks`` and the pose streams (one each
    per recording, named by ``per``: ``--input``, ``--recordings``)."""
    rec = p.add_argument_group("recordings")
    add_reading_options(rec, chunk)
    rec.add_argument("--depth", metavar="DIR", help="numbered depth frames for a video")
    pose = p.add_argument_group("held object from pose streams (euclidean distance)")
    each = f" (one per {per})"
    lists = (
        (
            rec,
            "--held-trajectory",
            "FILE",
            "held positions per frame, camera frame, metres: CSV frame,x,y,z or .npy [t, 3]" + each,
        ),
        (
            rec,
            "--held-masks",
            "DIR",
            "per-frame masks of the held object, numbered like the frames" + each,
        ),
        (
            pose,
            "--held-pose",
            "TOPIC_OR_FILE",
            "world-frame pose of the held object: a bag "
            "topic (PoseStamped/TransformStamped), the authors' pose_data.npz or a CSV t,x,y,z"
            + each,
        ),
        (
            pose,
            "--camera-pose",
            "TOPIC_OR_FILE",
            "camera-to-world pose: a static 4x4 (.npy/.json) or a stream as --held-pose",
        ),
    )
    for group, flag, metavar, text in lists:
        group.add_argument(flag, action="append", default=[], metavar=metavar, help=text)
    pose.add_argument(
        "--camera-frame",
        choices=("optical", "ros"),
        default="optical",
        help="the camera pose's frame: optical (x right, y down, z forward) or a ROS body "
        "frame (x forward, y left, z up)" + D,
    )
    pose.add_argument(
        "--pose-tolerance",
        type=non_negative_float,
        default=0.02,
        metavar="S",
        help="seconds between a frame and its nearest pose" + D,
    )


def add_rerun_option(p) -> None:
    """``--rerun FILE.rrd``: a Rerun recording of the run (the rerun-sdk extra)."""
    p.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="also write a Rerun recording of the run: frames, risk images, map, paths, "
        "values on one timeline (pip install 'jaxrisk[rerun]'; open with: rerun FILE.rrd)",
    )


def check_rerun(args) -> None:
    """``--rerun``, when given, checked before any work (a writable ``.rrd`` path; rerun-sdk
    installed)."""
    if getattr(args, "rerun", None):
        from jaxrisk.writers.rerun_log import check_rrd_path

        check_rrd_path(args.rerun)
