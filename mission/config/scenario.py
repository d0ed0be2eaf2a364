"""Scenario files: YAML -> one validated, frozen parameter object per section.

The loader is generic: each section maps to a frozen dataclass owned by the module of
its concept, whose ``__post_init__`` validates it and raises the field's error
(:class:`planner.errors.ParamError` for the planner's sections,
:class:`mission.errors.FieldError` for mission's). This module is the boundary: it
turns either into one :class:`mission.errors.ScenarioError` naming the file, the field
path, the allowed range and the value, so a user reads
``scenarios/x.yaml: formation.overlap_w: must be in [0, 1), got 1.2``.

Sections (all optional except ``model``; every field has a default):

=============  ==========================================
``model``      :class:`planner.model_io.ModelSpec`
``camera``     :class:`planner.formation.Camera`
``formation``  :class:`planner.formation.FormationSpec`
``viewpoints`` :class:`planner.viewpoints.ViewpointParams`
``coverage``   :class:`planner.coverage.CoverageParams`
``solver``     :class:`planner.solve.SolverParams`
``origin``     :class:`mission.config.origin.GeoOrigin`
``vehicle``    :class:`mission.config.vehicle_profile.VehicleProfile`
``mission``    :class:`mission.config.params.MissionParams`
``routing``    :class:`planner.routing.RoutingParams`
``aim``        :class:`planner.aim.AimParams` (per-drone aim, the default, or the
               paper's parallel cameras)
=============  ==========================================

Reading the file is bounded before anything is built (:func:`parse_scenario_yaml`): at
most :data:`MAX_SCENARIO_BYTES`, nesting at most :data:`MAX_DEPTH` levels, and at most
:data:`MAX_NODES` nodes once every alias is expanded (PyYAML's ``SafeLoader`` shares an
aliased node, but the sections are copied node by node, so a "billion laughs" document of
a few hundred bytes would expand to billions); recursive aliases are refused. A scenario
is a few dozen lines: these bounds are 100 to 1000 times what a real one needs. The
``name`` becomes the default output folder ``out/<name>``: it must be a plain folder
name (no path separator, not starting with a dot, at most :data:`MAX_NAME_CHARS`
characters), so a scenario cannot make ``plan-mission`` write outside ``out/``.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mission.config.origin import GeoOrigin
from mission.config.params import MissionParams
from mission.config.vehicle_profile import VehicleProfile
from mission.errors import FieldError, ScenarioError
from planner.aim import AimParams
from planner.coverage import CoverageParams
from planner.errors import ParamError
from planner.formation import Camera, FormationSpec
from planner.model_io import ModelSpec
from planner.routing import RoutingParams
from planner.solve import SolverParams
from planner.viewpoints import ViewpointParams

SECTIONS: dict[str, type] = {
    "model": ModelSpec,
    "camera": Camera,
    "formation": FormationSpec,
    "viewpoints": ViewpointParams,
    "coverage": CoverageParams,
    "solver": SolverParams,
    "origin": GeoOrigin,
    "vehicle": VehicleProfile,
    "mission": MissionParams,
    "routing": RoutingParams,
    "aim": AimParams,
}
TOP_LEVEL = {"name", "description", *SECTIONS}

#: Largest scenario file read (bytes).
MAX_SCENARIO_BYTES = 1_000_000
#: Deepest nesting of lists and mappings (the deepest real field, ``geofence_m``, needs 3).
MAX_DEPTH = 32
#: Most nodes (scalars, lists, mappings) once every alias is expanded.
MAX_NODES = 100_000
#: Longest scenario name (it names the default output folder).
MAX_NAME_CHARS = 100

#: The built-in scenario used when ``plan-mission`` gets no file: a small procedural
#: building that plans in a few seconds. Kept in code so an installed package has it.
BUILTIN_NAME = "builtin:small_tower"
BUILTIN_SCENARIO: dict[str, Any] = {
    "name": "small_tower",
    "description": "Built-in default: a small procedural L-shaped building, 4 drones in 2 x 2.",
    "model": {"procedural": "small_tower"},
}


@dataclass(frozen=True)
class Scenario:
    """A whole validated scenario. ``raw`` is the parsed YAML (attached to flight logs)."""

    name: str
    source: str
    model: ModelSpec
    camera: Camera = field(default_factory=Camera)
    formation: FormationSpec = field(default_factory=FormationSpec)
    viewpoints: ViewpointParams = field(default_factory=ViewpointParams)
    coverage: CoverageParams = field(default_factory=CoverageParams)
    solver: SolverParams = field(default_factory=SolverParams)
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    vehicle: VehicleProfile = field(default_factory=VehicleProfile)
    mission: MissionParams = field(default_factory=MissionParams)
    routing: RoutingParams = field(default_factory=RoutingParams)
    aim: AimParams = field(default_factory=AimParams)
    description: str = ""
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)


def _freeze(value: Any) -> Any:
    """YAML lists become tuples so that the frozen dataclasses stay hashable."""
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, dict):
        return {k: _freeze(v) for k, v in value.items()}
    return value


def build_section(cls: type, data: Any, section: str, source: str) -> Any:
    """Build one section's dataclass from a mapping, naming ``source`` and the field on error."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: {section}: must be a mapping of fields, got {data!r}")
    allowed = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(map(str, data)) - allowed)
    if unknown:
        raise ScenarioError(
            f"{source}: {section}.{unknown[0]}: unknown field (allowed: {', '.join(sorted(allowed))})"
        )
    values = {k: _freeze(v) for k, v in data.items()}
    try:
        return cls(**values)
    except (ParamError, FieldError) as e:
        raise ScenarioError(f"{source}: {section}.{e.field}: {e.reason}") from e
    except (TypeError, ValueError) as e:
        # a check that failed without naming its field: find the field alone
        name = _failing_field(cls, values)
        where = section if name is None else f"{section}.{name}"
        got = "" if name is None else f", got {values[name]!r}"
        raise ScenarioError(f"{source}: {where}: {e}{got}") from e


def _failing_field(cls: type, values: Mapping[str, Any]) -> str | None:
    """The first field that fails on its own (the others at their defaults), or None."""
    for name, value in values.items():
        try:
            cls(**{name: value})
        except (TypeError, ValueError):
            return name
    return None


def name_problem(name: Any) -> str:
    """Why ``name`` cannot name the output folder ``out/<name>`` ('' when it can)."""
    if not isinstance(name, str) or not name:
        return f"must be a non-empty string, got {name!r}"
    if len(name) > MAX_NAME_CHARS:
        return f"must be at most {MAX_NAME_CHARS} characters, got {len(name)}"
    if "/" in name or "\\" in name or name.startswith(".") or any(ord(c) < 32 for c in name):
        return (f"must be a plain folder name (no '/' or '\\', not starting with '.', no control "
                f"characters): it names the output folder out/<name>; got {name!r}")
    return ""


def scenario_from_dict(data: Any, *, source: str, base_dir: Path | None = None) -> Scenario:
    """Validate a parsed scenario mapping. Relative model paths resolve against ``base_dir``."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: the scenario must be a YAML mapping of sections, got {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - TOP_LEVEL)
    if unknown:
        raise ScenarioError(f"{source}: {unknown[0]}: unknown section (allowed: {', '.join(sorted(TOP_LEVEL))})")
    if "model" not in data:
        raise ScenarioError(f"{source}: model: missing (give model.path or model.procedural)")
    raw = copy.deepcopy(dict(data))
    sections: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        section_data = data.get(name)
        if name == "model" and isinstance(section_data, Mapping) and section_data.get("path") and base_dir:
            p = Path(str(section_data["path"])).expanduser()
            if not p.is_absolute():
                section_data = {**section_data, "path": str((base_dir / p).resolve())}
        sections[name] = build_section(cls, section_data, name, source)
    scenario_name = data.get("name", Path(source).stem)
    problem = name_problem(scenario_name)
    if problem:
        raise ScenarioError(f"{source}: name: {problem}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{source}: description: must be a string, got {description!r}")
    return Scenario(name=scenario_name, source=source, description=description, raw=raw, **sections)


def _expanded_nodes(root: yaml.Node, source: str) -> int:
    """The nodes of ``root`` counted as if every alias were copied out (a shared node
    counts once per reference), without copying; :class:`ScenarioError` on a recursive
    alias, on more than :data:`MAX_NODES` nodes, or on nesting deeper than
    :data:`MAX_DEPTH` once aliases are followed."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()

    def children(node: yaml.Node) -> list[yaml.Node]:
        if isinstance(node, yaml.SequenceNode):
            return list(node.value)
        if isinstance(node, yaml.MappingNode):
            return [x for pair in node.value for x in pair]
        return []

    def size(node: yaml.Node, depth: int) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in on_path:
            raise ScenarioError(f"{source}: line {node.start_mark.line + 1}: a recursive alias "
                                "(an anchor used inside itself) is not allowed")
        if depth > MAX_DEPTH:
            raise ScenarioError(f"{source}: line {node.start_mark.line + 1}: nested deeper than "
                                f"{MAX_DEPTH} levels once aliases are followed")
        on_path.add(key)
        n = 1
        for child in children(node):
            n += size(child, depth + 1)
            if n > MAX_NODES:
                raise ScenarioError(f"{source}: expands to more than {MAX_NODES:,} values once its "
                                    "aliases (*name) are expanded; a scenario needs a few dozen")
        on_path.discard(key)
        sizes[key] = n
        return n

    return size(root, 0)


def parse_scenario_yaml(text: str, source: str) -> Any:
    """Parse a scenario document with PyYAML's safe loader, within the bounds of the
    module docstring; :class:`ScenarioError` naming ``source`` otherwise.

    The nesting is checked on the parser's event stream (iterative, nothing built), then
    the node graph is composed (recursive, but now shallow) and its expanded size
    counted, and only then are Python objects constructed.
    """
    try:
        depth = 0
        for ev in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(ev, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                depth += 1
                if depth > MAX_DEPTH:
                    raise ScenarioError(f"{source}: line {ev.start_mark.line + 1}: nested deeper than "
                                        f"{MAX_DEPTH} levels (a scenario needs 3)")
            elif isinstance(ev, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                depth -= 1
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        if root is None:
            return None
        _expanded_nodes(root, source)
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {e}") from e
    except RecursionError as e:  # not reached within the bounds above; never a traceback
        raise ScenarioError(f"{source}: nested too deeply") from e


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario YAML file; ``None`` gives the built-in default."""
    if path is None:
        return scenario_from_dict(BUILTIN_SCENARIO, source=BUILTIN_NAME)
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{p}: scenario file not found")
    try:
        size = p.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(f"{p}: the scenario file is {size:,} bytes; at most {MAX_SCENARIO_BYTES:,} "
                                "(a scenario is a few dozen lines)")
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{p}: cannot read the scenario: {e}") from e
    data = parse_scenario_yaml(text, str(p))
    return scenario_from_dict(data, source=str(p), base_dir=p.parent)
