"""A sweep's directory: ``sweep.json`` (what it runs), ``trials.parquet`` (one row per finished trial, rewritten
atomically after each one, so an interrupted sweep keeps every trial that finished), ``summary.json`` and
``map.png``; a lock file while a sweep writes it."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from upright.errors import UprightError
from upright.outputs import check_output_path, lock_file

FILES = ("sweep.json", "trials.parquet", "summary.json", "map.png")
LOCK = ".lock"


def ensure_dir(out: Path) -> None:
    """Create ``out`` (and its parents), or say in one line why it cannot be a sweep's directory."""
    check_output_path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UprightError(f"--out {out}: cannot create it ({exc.strerror})") from None
    if not os.access(out, os.W_OK):
        raise UprightError(f"--out {out}: not writable")


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Create ``out`` and hold ``out/.lock`` for the body (`upright.outputs.lock_file`)."""
    ensure_dir(out)
    with lock_file(out / LOCK, out):
        yield


def prepare(out: Path, spec: dict[str, Any], *, resume: bool, overwrite: bool) -> list[dict[str, Any]]:
    """Make ``out`` ready for the sweep ``spec``; return the rows already there (``resume``). Refuses a
    directory that holds another sweep, or anything else, unless ``overwrite`` (which removes only a sweep's
    own files). ``out`` exists (`locked` made it)."""
    spec_file = out / "sweep.json"
    others = sorted(p.name for p in out.iterdir() if p.name not in FILES and not p.name.startswith("."))
    if others and not spec_file.exists():
        raise UprightError(f"--out {out}: holds other files ({', '.join(others[:3])}); give an empty or new directory")
    if spec_file.exists() and not overwrite:
        try:
            old = json.loads(spec_file.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if not resume:
            raise UprightError(f"--out {out}: holds a sweep already; --resume finishes it, --overwrite replaces it")
        if old != spec:
            same_sweep = isinstance(old, dict) and _without_hash(old) == _without_hash(spec)
            if same_sweep:
                raise UprightError(
                    f"--out {out}: the scenario file changed since this sweep began; --overwrite starts it again"
                )
            raise UprightError(f"--out {out}: holds a different sweep ({old}); --overwrite replaces it")
        return read_rows(out)
    for name in FILES:
        (out / name).unlink(missing_ok=True)
    write_json(spec_file, spec)
    return []


def _without_hash(spec: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in spec.items() if k != "scenario_sha256"}


def read_rows(out: Path) -> list[dict[str, Any]]:
    path = out / "trials.parquet"
    if not path.exists():
        return []
    import pyarrow.parquet as pq

    return list(pq.read_table(path).to_pylist())


def write_rows(out: Path, rows: list[dict[str, Any]]) -> Path:
    """Write every row to ``trials.parquet`` (through a temporary file renamed into place)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = out / "trials.parquet"
    tmp = path.with_suffix(".parquet.tmp")
    columns = list(dict.fromkeys(k for r in rows for k in r))  # a refused trial has no metrics: fill with null
    ordered = [{k: r.get(k) for k in columns} for r in sorted(rows, key=lambda r: r["trial"])]
    pq.write_table(pa.Table.from_pylist(ordered), tmp)
    os.replace(tmp, path)
    return path


def write_json(path: Path, data: Any) -> Path:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)
    return path
