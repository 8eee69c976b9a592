"""PLY files (Stanford polygon format), NumPy only: points with properties, triangle meshes.

:func:`write_ply` writes ``binary_little_endian`` 1.0 with one ``vertex`` element (any
number of scalar properties) and an optional ``face`` element (``list uchar int
vertex_indices``), atomically. :func:`read_ply` reads that and ASCII PLY back, so exported
maps round-trip without a third-party reader; viewers (MeshLab, CloudCompare, Open3D,
Blender) read the files as they are.
"""

import os
from dataclasses import dataclass, field

import numpy as np

from jaxrisk.writers.atomic import write_atomic

_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int"}
_NAMES |= {"u4": "uint", "f4": "float", "f8": "double"}


@dataclass
class PlyData:
    """A PLY file's contents.

    Attributes:
        vertex: property name → ``[V]`` array, in file order.
        faces: ``[F, 3]`` int32 triangle vertex indices (empty without a face element).
        comments: the header's comment lines.
    """

    vertex: dict[str, np.ndarray]
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    comments: list[str] = field(default_factory=list)


def write_ply(
    path: str | os.PathLike,
    vertex: dict[str, np.ndarray],
    faces: np.ndarray | None = None,
    comments: tuple[str, ...] = (),
) -> None:
    """Write vertices with named scalar properties (and triangles) to ``path``, atomically.

    Args:
        path: the ``.ply`` file.
        vertex: name → ``[V]`` array; ``x``, ``y``, ``z`` first by convention. Float arrays
            are written as float32, bools as uchar, integers in their own width.
        faces: optional ``[F, 3]`` vertex indices.
        comments: header comment lines (no newlines).

    Raises:
        ValueError: properties of different lengths or non-1-D, bad face indices.
    """
    columns = {}
    sizes = {name: np.shape(v) for name, v in vertex.items()}
    if not vertex or len(set(sizes.values())) != 1 or len(next(iter(sizes.values()))) != 1:
        raise ValueError(f"vertex properties must be 1-D arrays of one length, got {sizes}")
    for name, values in vertex.items():
        if not name.isidentifier():
            raise ValueError(f"PLY property names must be identifiers, got {name!r}")
        values = np.asarray(values)
        if values.dtype == bool:
            values = values.astype(np.uint8)
        elif values.dtype.kind == "f":
            values = values.astype(np.float32)
        elif values.dtype.kind in "iu" and values.dtype.itemsize == 8:
            values = values.astype(np.int32 if values.dtype.kind == "i" else np.uint32)
        columns[name] = values.astype(values.dtype.newbyteorder("<"))
    count = len(next(iter(columns.values())))
    lines = ["ply", "format binary_little_endian 1.0"]
    lines += [f"comment {c}" for c in comments if "\n" not in c]
    lines.append(f"element vertex {count}")
    lines += [f"property {_NAMES[v.dtype.str[1:]]} {k}" for k, v in columns.items()]
    body = np.empty(count, [(k, v.dtype) for k, v in columns.items()])
    for k, v in columns.items():
        body[k] = v
    data = [body.tobytes()]
    if faces is not None:
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must have shape [F, 3], got {faces.shape}")
        if faces.size and (faces.min() < 0 or faces.max() >= count):
            raise ValueError(
                f"face indices must be in [0, {count}), got {faces.min()}..{faces.max()}"
            )
        lines += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
        rows = np.empty(len(faces), [("n", "u1"), ("v", "<i4", (3,))])
        rows["n"], rows["v"] = 3, faces
        data.append(rows.tobytes())
    header = "\n".join([*lines, "end_header"]) + "\n"
    write_atomic(path, header.encode("ascii") + b"".join(data))


def read_ply(path: str | os.PathLike) -> PlyData:
    """Read a PLY file (binary little endian or ASCII) with vertices and optional triangles.

    Raises:
        ValueError: not a PLY file, an unsupported layout, or a truncated body.
    """
    with open(path, "rb") as f:
        raw = f.read()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise ValueError(f"{path}: not a PLY file")
    stop = raw.index(b"\n", end) + 1
    header = raw[:stop].decode("ascii", "replace").splitlines()
    fmt, comments, elements = None, [], []
    for line in header[1:-1]:
        words = line.split()
        if not words:
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "comment":
            comments.append(line[len("comment ") :])
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            elements[-1][2].append(words[1:])
    if fmt not in ("binary_little_endian", "ascii"):
        raise ValueError(f"{path}: PLY format {fmt!r} is not supported")
    body, out = raw[stop:], PlyData({})
    text = body.decode("ascii").split() if fmt == "ascii" else None
    offset = 0
    for name, count, props in elements:
        if any(p[0] == "list" for p in props):
            if name != "face" or len(props) != 1:
                raise ValueError(f"{path}: only a face element may hold a list property")
            out.faces, offset = _faces(path, props[0], count, body, text, offset)
            continue
        dtype = np.dtype([(p[-1], "<" + _TYPES[p[0]]) for p in props])
        if text is not None:
            values = np.array(text[offset : offset + count * len(props)], np.float64)
            if values.size != count * len(props):
                raise ValueError(f"{path}: the {name} element is truncated")
            table = values.reshape(count, len(props))
            rows = {p[-1]: table[:, i].astype(dtype[i]) for i, p in enumerate(props)}
            offset += count * len(props)
        else:
            if len(body) < offset + count * dtype.itemsize:
                raise ValueError(f"{path}: the {name} element is truncated")
            array = np.frombuffer(body, dtype, count, offset)
            rows = {k: array[k].copy() for k in dtype.names}
            offset += count * dtype.itemsize
        if name == "vertex":
            out.vertex = rows
    out.comments = comments
    return out


def _faces(path, prop, count, body, text, offset) -> tuple[np.ndarray, int]:
    """Triangles of a ``property list <count type> <index type>`` element."""
    _, size_type, index_type, _ = prop
    if text is not None:
        faces = np.array(text[offset : offset + 4 * count], np.int64).reshape(count, 4)
        if len(faces) and not np.all(faces[:, 0] == 3):
            raise ValueError(f"{path}: only triangle faces are supported")
        return faces[:, 1:].astype(np.int32), offset + 4 * count
    row = np.dtype([("n", "<" + _TYPES[size_type]), ("v", "<" + _TYPES[index_type], (3,))])
    if len(body) < offset + count * row.itemsize:
        raise ValueError(f"{path}: the face element is truncated")
    faces = np.frombuffer(body, row, count, offset)
    if len(faces) and not np.all(faces["n"] == 3):
        raise ValueError(f"{path}: only triangle faces are supported")
    return faces["v"].astype(np.int32), offset + count * row.itemsize
