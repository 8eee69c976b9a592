"""A :class:`~jaxrisk.CostMap` written as robots consume it, one output set.

``export_costmap(cmap, out_dir, held_names)`` writes, swapped in whole:

- ``costmap.npz``: ``values [m, nx, ny, nz]`` float32, ``origin [3]``, ``resolution``,
  ``frame`` (the world frame's name), ``statistic`` (the frame statistic the values
  hold), ``held_names [m]``, ``plane`` (−1 for 3-D, else the flat axis);
- per held object ``KEY.pgm`` + ``KEY.yaml``: a 2-D slice in the ROS ``map_server`` format
  (8-bit greyscale, ``negate: 0``, so a pixel's occupancy (255 − p)/255 is its risk;
  ``mode: scale`` passes intermediate risks to the costmap as costs); rows run from +y at
  the top; ``origin`` is the lower-left *corner* of the lower-left cell (x, y, yaw), as
  map_server and costmap_2d read it: cell (i, j)'s centre, origin + (i + ½, j + ½) ·
  resolution, is node (i, j), where its value was computed — so the YAML's origin is the
  first node less half a cell. The slice is of the x–y plane at ``height`` (nearest node
  layer; a 2-D costmap's own plane);
- per held object ``KEY.png``: that slice, turbo-coloured, enlarged, with a colour bar.
"""

import io
import os

import numpy as np

from jaxrisk.maps.costmap import CostMap
from jaxrisk.writers.atomic import atomic_directory, check_output_set, write_atomic
from jaxrisk.writers.media import colorize, write_png
from jaxrisk.writers.names import file_name, unique_names
from jaxrisk.writers.pictures import colour_bar, enlarge

MARKER = "costmap.npz"


def costmap_slice(cmap: CostMap, held: int = 0, height: float | None = None) -> dict:
    """The x–y slice of held object ``held`` at ``height`` (the nearest node layer; a 2-D
    costmap's own plane): ``values [ny, nx]`` with row 0 at the lowest y, ``origin``
    (x, y) of node (0, 0), ``z`` of the layer."""
    if not 0 <= held < cmap.m:
        raise ValueError(f"held index must be in [0, {cmap.m}), got {held}")
    values = np.asarray(cmap.values[held], np.float32)  # [nx, ny, nz]
    origin = np.asarray(cmap.origin, np.float64)
    if cmap.plane is not None and cmap.plane != 2:
        raise ValueError(
            f"a map_server slice is of the x–y plane; this costmap is flat in axis {cmap.plane}"
        )
    if cmap.plane == 2 or values.shape[2] == 1:
        layer = 0
    elif height is None:
        raise ValueError("height: which z the x–y slice of a 3-D costmap is at (metres)")
    else:
        if not np.isfinite(height):
            raise ValueError(f"height must be a finite number of metres, got {height!r}")
        layer = int(np.clip(round((height - origin[2]) / cmap.resolution), 0, values.shape[2] - 1))
    z = origin[2] + layer * cmap.resolution
    return dict(values=values[:, :, layer].T, origin=origin[:2], z=float(z))


def pgm(values: np.ndarray) -> bytes:
    """A binary (P5) 8-bit PGM of risks ``[rows, cols]`` in [0, 1], row 0 the image's top:
    pixel 255·(1 − risk) (white free, black risky)."""
    risk = np.clip(np.nan_to_num(np.asarray(values, np.float64), nan=1.0), 0.0, 1.0)
    pixels = np.round(255.0 * (1.0 - risk)).astype(np.uint8)  # not finite: risky
    rows, cols = pixels.shape
    return f"P5\n{cols} {rows}\n255\n".encode() + pixels.tobytes()


def map_yaml(image: str, resolution: float, node, occupied: float, free: float, note: str):
    """The ``map_server`` YAML of ``image`` whose cell (0, 0) is centred on ``node`` (x, y):
    the YAML's ``origin`` is that cell's lower-left corner (numbers written exactly)."""
    x, y = (float(v) - 0.5 * float(resolution) for v in node)
    return (
        f"# {note}\n"
        f"image: {image}\n"
        "mode: scale\n"
        f"resolution: {float(resolution)!r}\n"
        f"origin: [{x!r}, {y!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {occupied:.6g}\n"
        f"free_thresh: {free:.6g}\n"
    )


def export_costmap(
    cmap: CostMap,
    out_dir: str | os.PathLike,
    held_names,
    *,
    height: float | None = None,
    frame: str = "world",
    occupied: float = 0.65,
    free: float = 0.196,
) -> list[str]:
    """Write ``cmap`` into ``out_dir`` (one set, swapped in whole); returns the file names.

    Args:
        cmap: the costmap.
        out_dir: a new, empty or earlier costmap output directory.
        held_names: ``m`` names of the held objects; the files' keys are the names with
            anything but letters, digits, ``.``, ``_``, ``-`` as ``_`` (``solo_cup``,
            ``solo_cup-2``).
        height: z of the map_server slice of a 3-D costmap (nearest node layer).
        frame: the name of the world frame, for the ``.npz`` (e.g. ``map``, ``camera``).
        occupied, free: the map_server thresholds on risk, 0 ≤ free < occupied ≤ 1.
    """
    if not isinstance(cmap, CostMap):
        raise TypeError(f"cmap must be a jaxrisk.CostMap, got {type(cmap).__name__}")
    names = [str(n) for n in held_names]
    if len(names) != cmap.m:
        raise ValueError(f"held_names must name the {cmap.m} held objects, got {len(names)}")
    if not (0.0 <= free < occupied <= 1.0):
        raise ValueError(f"thresholds must satisfy 0 ≤ free < occupied ≤ 1, got {free}, {occupied}")
    slices = [costmap_slice(cmap, i, height) for i in range(cmap.m)]  # errors before writing
    check_output_set(out_dir, MARKER, "costmap")
    keys = unique_names([file_name(n, "held") for n in names])
    stat = repr(cmap.config.frame_stat)
    files = []
    with atomic_directory(out_dir, marker=MARKER, what="costmap", option="out_dir") as tmp:
        for key, name, s in zip(keys, names, slices, strict=True):
            top_first = s["values"][::-1]  # image rows from +y down
            write_atomic(os.path.join(tmp, f"{key}.pgm"), pgm(top_first))
            note = (
                f"jaxrisk costmap: {name!r}, {stat} of the risk, frame {frame!r}, "
                f"x-y slice at z = {s['z']:.3f} m"
            )
            doc = map_yaml(f"{key}.pgm", cmap.resolution, s["origin"], occupied, free, note)
            write_atomic(os.path.join(tmp, f"{key}.yaml"), doc)
            picture = enlarge(colorize(top_first))
            bar = colour_bar(picture.shape[0], "risk")
            write_png(os.path.join(tmp, f"{key}.png"), np.concatenate([picture, bar], axis=1))
            files += [f"{key}.pgm", f"{key}.yaml", f"{key}.png"]
        buf = io.BytesIO()
        np.savez(
            buf,
            values=np.asarray(cmap.values, np.float32),
            origin=np.asarray(cmap.origin, np.float32),
            resolution=np.float32(cmap.resolution),
            frame=np.str_(frame),
            statistic=np.str_(stat),
            held_names=np.array(names),
            plane=np.int32(-1 if cmap.plane is None else cmap.plane),
        )
        write_atomic(os.path.join(tmp, MARKER), buf.getvalue())
    return [MARKER, *files]
