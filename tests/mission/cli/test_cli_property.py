"""Property: whatever scenario document or model file a user gives, ``plan-mission``
exits 0 or 2, with exactly one line on stderr when it is 2, never a traceback, within
4 GB of address space (the cap of the subprocess, :mod:`_capped`) and never by running
out of it.

Documents are drawn near the real schema (every section and field of the scenario, with
values from the defaults scaled by powers of ten to plain garbage), so that some plan
and most reach the checks deep inside; model files are random bytes, alone or behind a
real STL / PLY / OBJ header. Derandomised (the same examples on every run) and few, so
that the suite stays fast.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.config.scenario import SECTIONS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _capped import CappedPlanner  # noqa: E402

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def planner():
    p = CappedPlanner()
    yield p
    p.close()


GARBAGE = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
                    st.lists(st.floats(-1e4, 1e4), max_size=6), st.dictionaries(st.text(max_size=3), st.integers(),
                                                                                  max_size=2))


def _near(default):
    """Values near a field's default: scaled by powers of ten, negated, or garbage."""
    if isinstance(default, bool) or default is None or isinstance(default, (str, tuple)):
        return st.one_of(st.just(default), GARBAGE)
    if isinstance(default, (int, float)):
        scaled = st.sampled_from([-3, -1, 0, 1, 2, 3, 6, 300]).map(
            lambda k: default * 10.0 ** k if default else 10.0 ** k)
        ints = scaled.map(lambda x: int(x) if math.isfinite(x) and abs(x) < 1e18 else x) \
            if isinstance(default, int) else scaled
        return st.one_of(st.just(default), ints, st.just(-default), GARBAGE)
    return GARBAGE


def _section(cls):
    fields = [f for f in dataclasses.fields(cls) if f.init]
    pairs = {f.name: _near(f.default if f.default is not dataclasses.MISSING else None) for f in fields}
    return st.dictionaries(st.sampled_from(sorted(pairs)), st.none(), max_size=3).flatmap(
        lambda keys: st.fixed_dictionaries({k: pairs[k] for k in keys}))


MODEL = st.one_of(
    st.fixed_dictionaries({"procedural": st.just("small_tower")},
                          optional={"units": st.sampled_from(["m", "cm", "mm", "ft", "km"]),
                                    "scale": _near(1.0), "up_axis": st.sampled_from(["x", "y", "z", "w"]),
                                    "rotate_z_deg": _near(45.0)}),
    st.fixed_dictionaries({"path": st.sampled_from(["m.stl", "m.ply", "m.obj", "missing.stl"])}),
)
SECTION_NAMES = [n for n in SECTIONS if n != "model"]
DOCUMENT = st.fixed_dictionaries(
    {"name": st.one_of(st.just("p"), st.text(max_size=8)), "model": MODEL},
    optional={n: _section(SECTIONS[n]) for n in SECTION_NAMES},
)
HEADERS = [b"", b"solid s\n", b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
           b"property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n",
           b"ply\nformat binary_little_endian 1.0\nelement vertex 100000000\nproperty float x\nend_header\n",
           b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", b"\x00" * 80 + b"\xff\xff\xff\x7f"]
MODEL_BYTES = st.tuples(st.sampled_from(HEADERS), st.binary(max_size=2000)).map(lambda t: t[0] + t[1])


def _check(r, tmp: Path) -> None:
    assert r.rc in (0, 2), (r.rc, r.stderr[-3000:])
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    if r.rc == 2:
        assert len(r.err_lines) == 1 and r.err_lines[0].startswith("plan-mission: error: "), r.err_lines
        assert "ran out of memory" not in r.err_lines[0]
    else:
        assert json.loads((tmp / "out" / "missions.json").read_text())["manifest"]["files"]
    assert r.maxrss_mb < 4096 and r.wall_s < 90


@SETTINGS
@given(doc=DOCUMENT, model=MODEL_BYTES)
def test_random_scenario_documents(planner, tmp_path_factory, doc, model):
    tmp = tmp_path_factory.mktemp("prop")
    for ext in ("stl", "ply", "obj"):
        (tmp / f"m.{ext}").write_bytes(model)
    (tmp / "s.yaml").write_text(yaml.safe_dump(doc, allow_unicode=True))
    r = planner.run([tmp / "s.yaml", "-o", tmp / "out", "--solver", "baf", "--runs", "1", "--max-time", "60"],
                    cwd=tmp)
    _check(r, tmp)


@settings(max_examples=15, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(ext=st.sampled_from(["stl", "ply", "obj"]), model=MODEL_BYTES, text=st.one_of(st.none(), st.text(max_size=200)))
def test_random_bytes_as_models_and_random_text_as_scenarios(planner, tmp_path_factory, ext, model, text):
    tmp = tmp_path_factory.mktemp("bytes")
    (tmp / f"m.{ext}").write_bytes(model)
    (tmp / "s.yaml").write_text(f"name: b\nmodel: {{path: m.{ext}}}\n" if text is None else text)
    r = planner.run([tmp / "s.yaml", "-o", tmp / "out", "--solver", "baf", "--runs", "1", "--max-time", "60"],
                    cwd=tmp)
    _check(r, tmp)
