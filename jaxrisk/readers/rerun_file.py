"""Rerun recordings (``.rrd``) read back through Rerun's own reader, for checks and tests."""

import os

INSTALL = "pip install 'jaxrisk[rerun]' (the rerun-sdk package)"


def rerun_module():
    """``import rerun``, or an ImportError saying how to install it."""
    try:
        import rerun
    except ImportError as err:
        raise ImportError(f"Rerun output needs the rerun-sdk package: {INSTALL}") from err
    return rerun


def read_rrd(path) -> dict:
    """What an ``.rrd`` holds, through Rerun's own reader: ``{entity path: [rows]}``, each
    row a dict of its columns (timelines — ``frame``, ``time`` and ``log_time`` in ns —
    and components such as ``Scalars:scalars``); for tests and checks
    (``rerun.chunk.RrdReader``)."""
    rerun_module()
    import pyarrow as pa
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(os.fspath(path)).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        columns = {}
        for name, column in zip(batch.schema.names, batch.columns, strict=True):
            if pa.types.is_timestamp(column.type) or pa.types.is_duration(column.type):
                column = column.cast(pa.int64())  # nanoseconds, as numbers
            columns[name] = column.to_pylist()
        names = list(columns)
        rows = [dict(zip(names, v, strict=True)) for v in zip(*columns.values(), strict=True)]
        out.setdefault(str(chunk.entity_path), []).extend(rows)
    return out
