"""Atomic output folders: OUT is written whole beside itself, then swapped in at once.

::

    with staged_output(Path("out/twin_tower"), seal=seal_plan_set) as stage:
        write_json(stage / "report.json", report)
        ...

One plan set, all or nothing. Everything is written into a staging folder beside OUT
(``.OUT.staging-<pid>-XXXXXXXX``, same file system). When the ``with`` block finished
without an exception, ``seal(stage)`` runs (``plan-mission``: the manifest in
missions.json, :func:`mission.formats.manifest.seal_plan_set`), every file and folder of
the stage is flushed to disk (``fsync``), and the stage replaces OUT:

* OUT exists: the two folders are exchanged in one step (Linux ``renameat2`` with
  ``RENAME_EXCHANGE``), then the previous OUT, now under the staging name, is removed;
  where the exchange is not supported (another OS, some file systems) OUT is first
  renamed to ``.OUT.previous-<pid>`` and the stage renamed to OUT, then the previous
  one is removed;
* OUT does not exist: the stage is renamed to OUT.

So OUT is never a mix: a reader sees the whole previous set or the whole new one, and
nothing of the previous set survives (no stale ``uavN_sK.plan`` of an earlier plan with
more sorties). What a crash (power loss, ``kill -9``) leaves at each step:

=====================================  ==============================================
crash                                  left on disk
=====================================  ==============================================
while writing, sealing or flushing     OUT as it was; a staging folder (litter)
at the exchange                        OUT old or new, whole (one atomic step)
after the exchange, while removing     OUT new; the previous set under the staging
                                       name (litter)
fallback, between its two renames      no OUT; ``.OUT.previous-<pid>`` (the previous
                                       set, whole) and the staging folder
=====================================  ==============================================

The next run cleans up first (:func:`clean_litter`): staging folders whose process is
gone are removed, and a ``.OUT.previous-<pid>`` is renamed back to OUT when OUT is
missing (else removed). A staging folder of a process still running (another
``plan-mission`` on the same OUT) is left alone.

Files in the previous OUT that match ``keep`` (default :data:`KEEP`: the flight logs
``fly-mission`` writes into OUT by default) are carried over into the new OUT (hard
links where possible), after sealing: they are not part of the plan set and its
manifest does not list them.

On an exception inside the block, or an error while swapping, the staging folder is
removed, OUT is left as it was, and folders this created for it are removed again.
Errors of the file system are raised as :class:`OutputError` naming OUT.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import errno
import fnmatch
import json
import logging
import os
import re
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from mission.errors import MissionError

log = logging.getLogger(__name__)

#: Files of the previous OUT carried over into the new one (fly-mission's default logs).
KEEP = ("flight-*.mcap",)

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
#: Staging folders of this process that are in use (never litter, whatever the pid says).
_ACTIVE: set[str] = set()
_ACTIVE_LOCK = threading.Lock()


class OutputError(MissionError):
    """The output folder cannot be written."""


# ---------------------------------------------------------------------------------
# Names of the folders beside OUT
# ---------------------------------------------------------------------------------
def staging_prefix(out: Path) -> str:
    """The name prefix of OUT's staging folders (``.OUT.staging-``)."""
    return f".{out.name}.staging-"


def previous_prefix(out: Path) -> str:
    """The name prefix of OUT's moved-aside previous set (``.OUT.previous-``)."""
    return f".{out.name}.previous-"


def _pid_of(name: str, prefix: str) -> int | None:
    m = re.match(re.escape(prefix) + r"(\d+)(-|$)", name)
    return int(m.group(1)) if m else None


def _alive(pid: int | None) -> bool:
    if pid is None or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def clean_litter(out_dir: str | Path) -> list[Path]:
    """Remove what an earlier, killed run left beside OUT; returns what was removed.

    Staging folders of dead processes (and of this one, when not in use) are removed;
    with OUT missing, the newest ``.OUT.previous-<pid>`` of a dead process is renamed
    back to OUT (the fallback swap was cut between its renames), the others removed.
    A staging folder whose process still runs is kept.
    """
    out = Path(out_dir)
    parent = out.parent
    if not parent.is_dir():
        return []
    removed: list[Path] = []
    stage_prefix, prev_prefix = staging_prefix(out), previous_prefix(out)
    try:
        entries = sorted(parent.iterdir(), key=lambda p: p.name)
    except OSError:
        return []
    with _ACTIVE_LOCK:
        active = set(_ACTIVE)
    previous = []
    for p in entries:
        if p.name.startswith(stage_prefix):
            pid = _pid_of(p.name, stage_prefix)
            if str(p) in active or (pid != os.getpid() and _alive(pid)):
                continue
            removed.append(p)
        elif p.name.startswith(prev_prefix):
            if not _alive(_pid_of(p.name, prev_prefix)) or _pid_of(p.name, prev_prefix) == os.getpid():
                previous.append(p)
    if previous and not out.exists():
        newest = max(previous, key=lambda p: p.stat().st_mtime)
        try:
            os.rename(newest, out)
            log.warning("%s: restored the previous plan set from %s (a run was cut while swapping)", out, newest.name)
            previous.remove(newest)
        except OSError as e:
            log.warning("%s: cannot restore %s: %s", out, newest, e)
    removed.extend(previous)
    for p in removed:
        _remove_tree(p)
        if not p.exists():
            log.info("%s: removed %s left by an earlier run", out, p.name)
    return [p for p in removed if not p.exists()]


# ---------------------------------------------------------------------------------
# The swap
# ---------------------------------------------------------------------------------
def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False where the
    system or the file system does not support it."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def swap_in(stage: Path, out: Path) -> Path | None:
    """Put the whole ``stage`` folder in place of ``out`` (see the module docstring).

    Returns where the previous OUT now is (to be removed), or None when there was none.
    On an error OUT is as it was.
    """
    if not out.exists():
        os.rename(stage, out)
        return None
    if _exchange(stage, out):
        return stage
    aside = out.parent / f"{previous_prefix(out)}{os.getpid()}"
    if aside.exists():
        _remove_tree(aside)
    os.rename(out, aside)
    try:
        os.rename(stage, out)
    except OSError:
        os.rename(aside, out)
        raise
    return aside


def _fsync_path(path: Path, *, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems do not sync folders
        pass
    finally:
        os.close(fd)


def fsync_tree(root: Path) -> None:
    """Flush every file and folder under ``root`` (and ``root``) to disk."""
    for dirpath, _, filenames in os.walk(root):
        for name in filenames:
            _fsync_path(Path(dirpath) / name)
        _fsync_path(Path(dirpath), directory=True)


def _remove_tree(path: Path) -> None:
    try:
        if path.is_symlink():  # OUT was a link to a folder: the link is what moved aside
            path.unlink()
            return
        shutil.rmtree(path)
    except FileNotFoundError:
        pass
    except OSError as e:
        log.warning("cannot remove %s (%s); the next run tries again", path, e)


def _remove_dirs(dirs: list[Path]) -> None:
    """Remove the folders this module created (deepest first), if still empty."""
    for d in sorted(dirs, key=lambda x: len(x.parts), reverse=True):
        with contextlib.suppress(OSError):
            d.rmdir()


def _carry_over(out: Path, stage: Path, keep: Sequence[str]) -> list[str]:
    """Link (or copy) the files of OUT matching ``keep`` into ``stage``; their names."""
    if not keep or not out.is_dir():
        return []
    carried = []
    for src in sorted(out.iterdir()):
        if not src.is_file() or not any(fnmatch.fnmatch(src.name, pat) for pat in keep):
            continue
        dst = stage / src.name
        if dst.exists():
            continue
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)
        carried.append(src.name)
    return carried


@contextlib.contextmanager
def staged_output(out_dir: str | Path, *, seal: Callable[[Path], None] | None = None,
                  keep: Sequence[str] = KEEP) -> Iterator[Path]:
    """Yield a staging folder; on success seal it and swap it in whole for ``out_dir``.

    seal : called with the staging folder once the block is done, before the swap.
    keep : name patterns of files of the previous OUT carried over (not sealed).
    Raises :class:`OutputError` when OUT cannot be created or replaced.
    """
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
        clean_litter(out)
        stage = Path(tempfile.mkdtemp(prefix=f"{staging_prefix(out)}{os.getpid()}-", dir=parent))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(stage, 0o777 & ~umask)  # mkdtemp makes it 0700; OUT gets the usual mode
    except OSError as e:
        _remove_dirs(created)
        raise OutputError(f"{out}: cannot create the output folder: {e.strerror or e}") from e
    with _ACTIVE_LOCK:
        _ACTIVE.add(str(stage))
    try:
        try:
            yield stage
        except OSError as e:
            raise OutputError(f"{out}: cannot write the outputs: {e}") from e
        try:
            if seal is not None:
                seal(stage)
            carried = _carry_over(out, stage, keep)
            fsync_tree(stage)
            previous = swap_in(stage, out)
            _fsync_path(parent, directory=True)
        except OSError as e:
            raise OutputError(f"{out}: cannot replace the output folder: {e.strerror or e}") from e
    except BaseException:
        _remove_tree(stage)
        _remove_dirs(created)
        raise
    finally:
        with _ACTIVE_LOCK:
            _ACTIVE.discard(str(stage))
    if carried:
        log.info("%s: kept %d file(s) of the previous set: %s", out, len(carried), ", ".join(carried))
    if previous is not None:
        _remove_tree(previous)


# ---------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------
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


__all__ = ["KEEP", "OutputError", "clean_litter", "fsync_tree", "read_leader_csv", "staged_output", "swap_in",
           "write_json", "write_leader_csv"]
