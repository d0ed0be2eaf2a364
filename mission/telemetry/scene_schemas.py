"""The JSON schema of ``foxglove.SceneUpdate`` (the ``/scene`` channel of ``plan.mcap`` and
of the flight log), as a named constant.

It follows Foxglove's published JSON schema (``foxglove/foxglove-sdk``,
``schemas/jsonschema/SceneUpdate.json``) field for field, with the newer optional fields
Colony never writes left out (``uuid``/``lineage`` of the primitives); every field that
schema requires is required here, so a message valid here is valid for Foxglove. Written
out by hand from the field list (not copied), with the building blocks shared.
"""

from __future__ import annotations

from typing import Any

SCENE_UPDATE_NAME = "foxglove.SceneUpdate"


def _obj(title: str, properties: dict[str, Any], required: list[str] | None = None,
         description: str = "") -> dict[str, Any]:
    o: dict[str, Any] = {"title": title, "type": "object", "properties": properties,
                         "required": list(properties) if required is None else required}
    if description:
        o["description"] = description
    return o


_NUMBER = {"type": "number"}
_BOOL = {"type": "boolean"}
_STRING = {"type": "string"}
_TIME = {
    "type": "object", "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0},
                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}
_DURATION = {
    "type": "object", "title": "duration",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}
_VECTOR3 = _obj("foxglove.Vector3", {c: _NUMBER for c in "xyz"})
_POINT3 = _obj("foxglove.Point3", {c: _NUMBER for c in "xyz"})
_QUATERNION = _obj("foxglove.Quaternion", {c: _NUMBER for c in "xyzw"})
_POSE = _obj("foxglove.Pose", {"position": _VECTOR3, "orientation": _QUATERNION})
_COLOR = _obj("foxglove.Color", {c: _NUMBER for c in "rgba"}, description="RGBA, each in [0, 1]")
_INDICES = {"type": "array", "items": {"type": "integer", "minimum": 0}}


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


ARROW = _obj("foxglove.ArrowPrimitive", {
    "pose": _POSE, "shaft_length": _NUMBER, "shaft_diameter": _NUMBER, "head_length": _NUMBER,
    "head_diameter": _NUMBER, "color": _COLOR,
}, description="An arrow along its pose's +x")
CUBE = _obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VECTOR3, "color": _COLOR})
SPHERE = _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VECTOR3, "color": _COLOR})
CYLINDER = _obj("foxglove.CylinderPrimitive", {
    "pose": _POSE, "size": _VECTOR3, "bottom_scale": _NUMBER, "top_scale": _NUMBER, "color": _COLOR,
})
LINE = _obj("foxglove.LinePrimitive", {
    "type": {"title": "foxglove.LineType", "oneOf": [
        {"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1}, {"title": "LINE_LIST", "const": 2},
    ]},
    "pose": _POSE, "thickness": _NUMBER, "scale_invariant": _BOOL, "points": _array(_POINT3), "color": _COLOR,
    "colors": _array(_COLOR), "indices": _INDICES,
})
TRIANGLES = _obj("foxglove.TriangleListPrimitive", {
    "pose": _POSE, "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR), "indices": _INDICES,
}, description="Triangles: points taken three at a time, through indices if given")
TEXT = _obj("foxglove.TextPrimitive", {
    "pose": _POSE, "billboard": _BOOL, "font_size": _NUMBER, "scale_invariant": _BOOL, "color": _COLOR,
    "text": _STRING,
})
MODEL = _obj("foxglove.ModelPrimitive", {
    "pose": _POSE, "scale": _VECTOR3, "color": _COLOR, "override_color": _BOOL, "url": _STRING,
    "media_type": _STRING, "data": {"type": "string", "contentEncoding": "base64"},
})
KEY_VALUE = _obj("foxglove.KeyValuePair", {"key": _STRING, "value": _STRING})

SCENE_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": _STRING, "id": _STRING, "lifetime": _DURATION, "frame_locked": _BOOL,
    "metadata": _array(KEY_VALUE), "arrows": _array(ARROW), "cubes": _array(CUBE), "spheres": _array(SPHERE),
    "cylinders": _array(CYLINDER), "lines": _array(LINE), "triangles": _array(TRIANGLES), "texts": _array(TEXT),
    "models": _array(MODEL),
}, description="A visual element in a 3D scene; its primitives share its frame")
SCENE_ENTITY_DELETION = _obj("foxglove.SceneEntityDeletion", {
    "timestamp": _TIME,
    "type": {"title": "foxglove.SceneEntityDeletionType",
             "oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
    "id": _STRING,
})
SCENE_UPDATE = _obj(SCENE_UPDATE_NAME, {
    "deletions": _array(SCENE_ENTITY_DELETION), "entities": _array(SCENE_ENTITY),
}, description="An update to the entities displayed in a 3D scene")

__all__ = ["SCENE_UPDATE", "SCENE_UPDATE_NAME"]
