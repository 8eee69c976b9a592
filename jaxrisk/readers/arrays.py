"""Array files read safely, arrays read a frame at a time, and pairing two time-stamp streams.

:class:`NpzArrays`, :func:`load_npy` and :func:`load_image` turn every decode failure (a
truncated archive, a pickle, a file that is not what its name says) into a ``ValueError``
naming the file. :class:`ArrayFrames` reads rows of an ``.npy`` file (or of an uncompressed
``.npz`` member, as ``np.savez`` writes) with plain file reads, so memory holds one frame,
not the file.
"""

import os
import pickle
import zipfile
import zlib
from collections.abc import Iterator, Mapping

import numpy as np

_DECODE = (ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error, pickle.UnpicklingError)


def _why(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}" if str(err) else type(err).__name__


class NpzArrays(Mapping):
    """The arrays of an ``.npz`` file, each read when first asked for (no pickles).

    Use as a context manager (or call :meth:`close`). ``files`` lists the names.

    Raises:
        FileNotFoundError: no file.
        ValueError: not a readable ``.npz`` archive, or an array in it that cannot be
            decoded (naming the file and the array).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        try:
            self._f = np.load(self.path, allow_pickle=False)
        except FileNotFoundError:
            raise
        except _DECODE as err:
            raise ValueError(f"{self.path}: not a readable .npz file ({_why(err)})") from err
        if not isinstance(self._f, np.lib.npyio.NpzFile):
            raise ValueError(f"{self.path}: expected an .npz archive, found a single .npy array")
        self.files = list(self._f.files)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.files:
            raise KeyError(name)
        try:
            return self._f[name]
        except _DECODE as err:
            raise ValueError(f"{self.path}: array {name!r} cannot be read ({_why(err)})") from err

    def __iter__(self) -> Iterator[str]:
        return iter(self.files)

    def __len__(self) -> int:
        return len(self.files)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "NpzArrays":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def load_npy(path: str | os.PathLike) -> np.ndarray:
    """A whole ``.npy`` array (no pickles); a decode failure is a ValueError naming the file."""
    path = os.fspath(path)
    try:
        array = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise
    except _DECODE as err:
        raise ValueError(f"{path}: not a readable .npy array ({_why(err)})") from err
    if not isinstance(array, np.ndarray):
        array.close()
        raise ValueError(f"{path}: expected an .npy array, found an .npz archive")
    return array


def load_image(path: str, flags: int) -> np.ndarray:
    """An image file (read by OpenCV with ``flags``) or an ``.npy`` array.

    Raises:
        ValueError: the file cannot be read or decoded (naming it).
    """
    if path.endswith(".npy"):
        return load_npy(path)
    import cv2

    image = cv2.imread(path, flags)
    if image is None:
        state = "is missing" if not os.path.isfile(path) else "cannot be decoded as an image"
        raise ValueError(f"{path}: {state}")
    return image


class ArrayFrames:
    """Rows of an ``.npy`` array (or an uncompressed ``.npz`` member) read one at a time
    with plain file reads: memory holds one frame, not the file (a memory map would keep
    every page it touched resident)."""

    def __init__(self, path: str, offset: int, shape: tuple, dtype: np.dtype):
        self.path, self.offset, self.shape, self.dtype = path, offset, tuple(shape), dtype
        self.row = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize

    @property
    def ndim(self) -> int:
        return len(self.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, i: int) -> np.ndarray:
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self.path}: row {i} of {len(self)}")
        with open(self.path, "rb") as f:
            f.seek(self.offset + (i % len(self)) * self.row)
            data = f.read(self.row)
        if len(data) != self.row:
            raise ValueError(f"{self.path}: truncated at row {i} of {len(self)}")
        return np.frombuffer(data, self.dtype).reshape(self.shape[1:])


def _header(f, where: str):
    version = np.lib.format.read_magic(f)
    read = (
        np.lib.format.read_array_header_1_0
        if version == (1, 0)
        else np.lib.format.read_array_header_2_0
    )
    shape, fortran, dtype = read(f)
    if fortran or dtype.hasobject or not shape:
        raise ValueError(f"{where}: expected a C-ordered numeric array with frames first")
    return shape, dtype


def npy_frames(path: str) -> ArrayFrames:
    """An ``.npy`` file's frames (:class:`ArrayFrames`)."""
    try:
        with open(path, "rb") as f:
            shape, dtype = _header(f, path)
            return ArrayFrames(path, f.tell(), shape, dtype)
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a readable .npy array ({err})") from err


def npz_member(path: str, name: str):
    """Array ``name`` of an ``.npz``: its frames read lazily when stored uncompressed (as
    ``np.savez`` writes), else loaded whole."""
    try:
        z = zipfile.ZipFile(path)
    except zipfile.BadZipFile as err:
        raise ValueError(f"{path}: not an .npz file ({err})") from err
    with z:
        try:
            info = z.getinfo(f"{name}.npy")
        except KeyError as err:
            raise ValueError(f"{path}: no array {name!r} (has {z.namelist()})") from err
        if info.compress_type == zipfile.ZIP_STORED:
            with open(path, "rb") as f:
                f.seek(info.header_offset + 26)
                lengths = np.frombuffer(f.read(4), "<u2")
                f.seek(info.header_offset + 30 + int(lengths[0]) + int(lengths[1]))
                shape, dtype = _header(f, f"{path} {name}")
                return ArrayFrames(path, f.tell(), shape, dtype)
    with NpzArrays(path) as f:
        return f[name]


def nearest_pairs(a: np.ndarray, b: np.ndarray, tolerance: float):
    """For each time ``a[i]``, the index of the nearest ``b`` and whether it is within
    ``tolerance`` (same unit). ``b`` need not be sorted."""
    order = np.argsort(b, kind="stable")
    sb = b[order]
    j = np.clip(np.searchsorted(sb, a), 1, max(len(sb) - 1, 1))
    left = np.clip(j - 1, 0, len(sb) - 1)
    right = np.clip(j, 0, len(sb) - 1)
    pick = np.where(np.abs(sb[left] - a) <= np.abs(sb[right] - a), left, right)
    return order[pick], np.abs(sb[pick] - a) <= tolerance
