"""What the recording tests share: a .rrd read back with rerun's own reader (``rerun.chunk.RrdReader``)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path


def read(path: Path, tables: bool = False) -> dict:
    """entity path -> {'static': merged static components, 'batches': record batches of temporal chunks};
    with ``tables`` also 'table': those batches as one pyarrow table, sorted by the 'time' column if
    it has one (None without temporal rows)."""
    from rerun.chunk import RrdReader

    out: dict = defaultdict(lambda: {"static": {}, "batches": []})
    for chunk in RrdReader(path).store().stream().to_chunks():
        rb = chunk.to_record_batch()
        e = out[chunk.entity_path]
        if chunk.is_static:
            for name in rb.schema.names:
                if not name.startswith("rerun."):
                    e["static"][name] = rb.column(name).to_pylist()[0]
        else:
            e["batches"].append(rb)
    if tables:
        import pyarrow as pa

        for e in out.values():
            table = pa.Table.from_batches(e["batches"]) if e["batches"] else None
            e["table"] = table.sort_by("time") if table is not None and "time" in table.column_names else table
    return dict(out)
