"""Atomic output folders: write into a staging folder beside OUT, move in on success.

::

    with staged_output(Path("out/twin_tower")) as stage:
        write_json(stage / "report.json", report)
        ...

Files are written into a temporary folder created beside OUT (same file system), and
moved into OUT with :func:`os.replace` only when the ``with`` block finished without an
exception. On an exception the staging folder is removed and OUT is left as it was
(folders this created for it are removed again). Each file appears in OUT whole; a file
of the same name from an earlier run is replaced, other files in OUT are kept.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from mission.errors import MissionError


class OutputError(MissionError):
    """The output folder cannot be written."""


@contextlib.contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """Yield a staging folder; move its files into ``out_dir`` if the block succeeds."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    created: list[Path] = []
    parent = out.parent
    missing = []
    p = parent
    while not p.exists():
        missing.append(p)
        p = p.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        created.extend(reversed(missing))
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.staging-", dir=parent))
    except OSError as e:
        _remove_dirs(created)
        raise OutputError(f"{out}: cannot create the output folder: {e}") from e
    try:
        yield stage
        made_out = not out.exists()
        out.mkdir(exist_ok=True)
        if made_out:
            created.append(out)
        for src in sorted(stage.rglob("*")):
            if src.is_dir():
                continue
            dst = out / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_dirs(created)
        raise
    shutil.rmtree(stage, ignore_errors=True)


def _remove_dirs(dirs: list[Path]) -> None:
    """Remove the folders this module created (deepest first), if still empty."""
    for d in sorted(dirs, key=lambda x: len(x.parts), reverse=True):
        with contextlib.suppress(OSError):
            d.rmdir()


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-able: {type(o).__name__}")


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON (numpy arrays and scalars allowed)."""
    path.write_text(json.dumps(obj, indent=2, default=_jsonable, allow_nan=False) + "\n", encoding="utf-8")


def write_leader_csv(path: Path, points_m: np.ndarray, look: np.ndarray) -> None:
    """leader_path.csv: columns x, y, z (metres), lx, ly, lz (unit look vector)."""
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["x", "y", "z", "lx", "ly", "lz"])
        for p, lk in zip(np.asarray(points_m), np.asarray(look)):
            w.writerow([f"{v:.4f}" for v in p] + [f"{v:.6f}" for v in lk])


def read_leader_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read leader_path.csv back: ``(points (n, 3), look (n, 3))``."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, :3], data[:, 3:6]
