"""Nested dicts of arrays on disk with orbax-checkpoint, restorable by structure.

Keys are strings on disk; ``int_keys`` turns the digit keys back into the ints that
``nnx.List`` children (a model's blocks) use in ``nnx.to_pure_dict``.
"""

import os

import numpy as np
import orbax.checkpoint as ocp


def _checkpointer() -> ocp.StandardCheckpointer:
    """A checkpointer of this process alone, also inside a ``jax.distributed`` job (where
    each process reads its own copy of a bundle: no barrier with the others)."""
    import jax

    if jax.process_count() == 1:
        return ocp.StandardCheckpointer()
    me = jax.process_index()
    local = ocp.options.MultiprocessingOptions(
        primary_host=me, active_processes={me}, barrier_sync_key_prefix=f"jaxrisk-process-{me}"
    )
    return ocp.StandardCheckpointer(multiprocessing_options=local)


def _local(target):
    """``target``'s shape structs placed on this process's first device."""
    import jax

    if jax.process_count() == 1:
        return target
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    return jax.tree.map(
        lambda x: (
            jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=device)
            if isinstance(x, jax.ShapeDtypeStruct) and x.sharding is None
            else x
        ),
        target,
    )


def save(directory: str | os.PathLike, tree: dict) -> None:
    """Write ``tree`` (nested dicts/lists of arrays) to ``directory``."""
    with _checkpointer() as ckptr:
        ckptr.save(os.path.abspath(os.fspath(directory)), string_keys(tree))


def restore(directory: str | os.PathLike, target: dict | None = None):
    """Read a tree back; without ``target`` as stored (nested dicts), else into its structure.

    Raises:
        ValueError: the directory holds no readable orbax checkpoint.
    """
    directory = os.path.abspath(os.fspath(directory))
    with _checkpointer() as ckptr:
        try:
            ckptr.metadata(directory)
        except Exception as err:
            raise ValueError(f"cannot read arrays at {directory!r}: {err}") from err
        return ckptr.restore(directory, None if target is None else _local(string_keys(target)))


def specs(directory: str | os.PathLike) -> dict[str, tuple[tuple[int, ...], str]]:
    """``path → (shape, dtype)`` of every stored array, read from the metadata only.

    Raises:
        ValueError: the directory holds no readable orbax checkpoint.
    """
    directory = os.path.abspath(os.fspath(directory))
    with _checkpointer() as ckptr:
        try:
            tree = ckptr.metadata(directory).item_metadata.tree
        except Exception as err:
            raise ValueError(f"cannot read arrays at {directory!r}: {err}") from err
    return spec_of(tree)


def spec_of(tree) -> dict[str, tuple[tuple[int, ...], str]]:
    """``path → (shape, dtype)`` of a tree of arrays or shape/dtype structs."""
    return {k: (tuple(v.shape), str(np.dtype(v.dtype))) for k, v in flat(tree)}


def flat(tree, prefix: str = ""):
    """``(path, leaf)`` pairs of nested dicts, paths joined with ``/``."""
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from flat(v, key + "/")
        else:
            yield key, v


def string_keys(tree):
    if isinstance(tree, dict):
        return {str(k): string_keys(v) for k, v in tree.items()}
    return tree


def int_keys(tree):
    if isinstance(tree, dict):
        return {
            (int(k) if isinstance(k, str) and k.isdigit() else k): int_keys(v)
            for k, v in tree.items()
        }
    return tree
