"""The plan set's manifest: name, size and SHA-256 of every file ``plan-mission`` wrote
into OUT, kept in missions.json under ``"manifest"``.

::

    "manifest": {
      "version": 1,
      "document_sha256": "…",               # missions.json itself, without this key
      "files": {"uav1.plan": {"size": 8123, "sha256": "…"}, "model.ply": {…}, …}
    }

The manifest is generic: it lists every file in OUT when the set is sealed
(:func:`seal_plan_set`, called by :func:`mission.formats.outputs.staged_output` after the
last output is written), whatever outputs there are (``.plan``, ``.waypoints``,
``model.ply``, ``report.json``, plots, and files other modules add later), except
missions.json, which cannot hold its own hash: ``document_sha256`` is the SHA-256 of its
canonical JSON (keys sorted, no spaces, UTF-8) without the ``"manifest"`` key, so an
edited missions.json is found as well (its waypoints are what the fleet sync reads).

:func:`manifest_problems` is the check ``fly-mission`` runs before it flies: every listed
file present with its size and hash, missions.json unedited, and no flyable file
(:data:`FLYABLE_SUFFIXES`) in OUT that the manifest does not list (a stale ``uav2_s2.plan``
of an earlier plan, a file copied in). Other unlisted files (flight logs, notes) are
ignored.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from mission.errors import PlanFileError

log = logging.getLogger(__name__)

MANIFEST_KEY = "manifest"
MANIFEST_VERSION = 1
MISSIONS_JSON = "missions.json"
#: Files a vehicle could be given: never accepted in OUT unless the manifest lists them.
FLYABLE_SUFFIXES = (".plan", ".waypoints")


def file_entry(data: bytes) -> dict[str, Any]:
    """The manifest entry of one file's content: ``{"size", "sha256"}``."""
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def document_digest(doc: Mapping[str, Any]) -> str:
    """SHA-256 of missions.json's canonical JSON without the ``"manifest"`` key."""
    body = {k: v for k, v in doc.items() if k != MANIFEST_KEY}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def set_files(root: Path) -> list[str]:
    """Every file under ``root`` but missions.json, as sorted relative POSIX names."""
    names = []
    for dirpath, _, filenames in os.walk(root):
        for name in filenames:
            rel = (Path(dirpath) / name).relative_to(root).as_posix()
            if rel != MISSIONS_JSON:
                names.append(rel)
    return sorted(names)


def build_manifest(root: Path, doc: Mapping[str, Any]) -> dict[str, Any]:
    """The manifest of the files under ``root`` and of the missions.json document ``doc``."""
    files = {name: file_entry((root / name).read_bytes()) for name in set_files(root)}
    return {"version": MANIFEST_VERSION, "document_sha256": document_digest(doc), "files": files}


def seal_plan_set(root: Path) -> None:
    """Add the manifest of every file under ``root`` to ``root/missions.json`` (written
    anew, whole). A folder without missions.json is left as it is (nothing to seal)."""
    mj = Path(root) / MISSIONS_JSON
    if not mj.is_file():
        log.info("%s: no missions.json, no manifest", root)
        return
    try:
        doc = json.loads(mj.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise PlanFileError(f"{mj}: cannot read it back to seal the plan set: {e}") from e
    doc[MANIFEST_KEY] = build_manifest(Path(root), doc)
    tmp = mj.with_name(f".{mj.name}.seal")
    tmp.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, mj)


def is_flyable(name: str) -> bool:
    """Whether a file of that name could be flown (a ``.plan`` or ``.waypoints``)."""
    return name.lower().endswith(FLYABLE_SUFFIXES)


def manifest_problems(doc: Mapping[str, Any], contents: Mapping[str, bytes | None],
                      names: Iterable[str]) -> list[str]:
    """What does not match the manifest of missions.json ``doc`` ([] when all does).

    contents : name -> the file's bytes (None: missing), for every listed file and every
        unlisted flyable one; names : every file now in OUT (relative names). Each
        problem starts with the file's name.
    """
    man = doc.get(MANIFEST_KEY)
    if man is None:
        return [f"{MISSIONS_JSON}: has no manifest (written before plan sets were sealed, or by hand)"]
    if not isinstance(man, Mapping) or man.get("version") != MANIFEST_VERSION or \
            not isinstance(man.get("files"), Mapping):
        return [f"{MISSIONS_JSON}: its manifest is not one this version reads"]
    problems = []
    if man.get("document_sha256") != document_digest(doc):
        problems.append(f"{MISSIONS_JSON}: edited after plan-mission (its content does not match its manifest)")
    listed = man["files"]
    for name in sorted(listed):
        entry = listed[name]
        data = contents.get(name)
        if data is None:
            problems.append(f"{name}: missing (the manifest lists it)")
        elif not isinstance(entry, Mapping) or file_entry(data) != {"size": entry.get("size"),
                                                                     "sha256": entry.get("sha256")}:
            problems.append(f"{name}: differs from the manifest (edited, or from another plan)")
    for name in sorted(set(names) - set(listed) - {MISSIONS_JSON}):
        if is_flyable(name):
            problems.append(f"{name}: not part of this plan set (the manifest does not list it)")
    return problems


__all__ = ["FLYABLE_SUFFIXES", "MANIFEST_KEY", "MANIFEST_VERSION", "MISSIONS_JSON", "build_manifest",
           "document_digest", "file_entry", "is_flyable", "manifest_problems", "seal_plan_set", "set_files"]
