"""The schema files are the contract: valid 2020-12, complete, and in step with the types."""

import json

import jsonschema
import msgspec
import orjson
import pytest
from samples import EXAMPLES

from netrobot import codec, keys, schemas
from netrobot.errors import SampleError
from netrobot.messages import SAMPLE_TYPES, Sample

HEADER_FIELDS = set(Sample.__struct_fields__)


def _registry():
    from referencing import Registry, Resource

    resources = [
        (json.loads(p.read_text())["$id"], Resource.from_contents(json.loads(p.read_text())))
        for p in schemas.schema_dir().glob("*.schema.json")
    ]
    return Registry().with_resources(resources)


@pytest.mark.parametrize("name", sorted(SAMPLE_TYPES))
def test_schema_file_is_valid_2020_12(name):
    doc = schemas.raw_schema(name)
    assert doc["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(doc)


def test_every_type_and_key_kind_has_a_schema_file():
    assert set(schemas.schema_names()) == set(SAMPLE_TYPES) == set(keys.KINDS.values())


def _normalise(prop: dict) -> object:
    """What both sides express: types, enums, bounds, nullability, item and ref shapes."""
    if "anyOf" in prop:
        return sorted((_normalise(p) for p in prop["anyOf"]), key=repr)
    if "$ref" in prop:
        return ("ref", prop["$ref"].split("/")[-1])
    bounds = ("minimum", "maximum", "exclusiveMinimum", "minLength", "maxLength", "minItems",
              "maxItems", "maxProperties", "pattern")
    out = {k: prop[k] for k in ("type", "enum", *bounds) if k in prop}
    if "propertyNames" in prop:
        out["names"] = _normalise(prop["propertyNames"])
    if "enum" in out:
        out["enum"] = sorted(out["enum"])
    if "items" in prop:
        out["items"] = _normalise(prop["items"])
    if "additionalProperties" in prop and isinstance(prop["additionalProperties"], dict):
        out["values"] = _normalise(prop["additionalProperties"])
    return out


@pytest.mark.parametrize("name", sorted(SAMPLE_TYPES))
def test_python_types_match_schema_files(name):
    """Fails when a field is added, removed, retyped or made optional on one side only."""
    generated = msgspec.json.schema(SAMPLE_TYPES[name])
    body = generated["$defs"][SAMPLE_TYPES[name].__name__]
    bundled = schemas.bundled_schema(name)
    assert set(body["properties"]) == set(bundled["properties"])
    for field, prop in body["properties"].items():
        assert _normalise(prop) == _normalise(bundled["properties"][field]), field
    assert set(body["required"]) == set(bundled["required"])
    for def_name, d in generated["$defs"].items():
        if def_name == SAMPLE_TYPES[name].__name__:
            continue
        file_def = bundled["$defs"][def_name]
        assert set(d["properties"]) == set(file_def["properties"])
        assert set(d.get("required", [])) == set(file_def.get("required", []))


@pytest.mark.parametrize("name", sorted(SAMPLE_TYPES))
def test_our_validation_agrees_with_a_reference_2020_12_validator(name):
    example = msgspec.to_builtins(EXAMPLES[name])
    reference = jsonschema.Draft202012Validator(schemas.raw_schema(name), registry=_registry())
    reference.validate(example)
    codec.decode_json(orjson.dumps(example), name)
    broken = [
        {**example, "unexpected": 1},
        {k: v for k, v in example.items() if k != "seq"},
        {**example, "seq": -1},
        {**example, "stamp_ns": "soon"},
        {**example, "source": ""},
    ]
    broken += [
        _violate(example, field, prop)
        for field, prop in schemas.bundled_schema(name)["properties"].items()
        if _bounded(prop)
    ]
    # every character set refuses a control character, a final newline included
    broken += [
        {**example, field: bad}
        for field, prop in schemas.bundled_schema(name)["properties"].items()
        if any("pattern" in alt for alt in prop.get("anyOf", [prop]))
        for bad in ("en-US\n", "a\x1bb", "a\x00")
    ]
    for bad in broken:
        assert not reference.is_valid(bad), bad
        with pytest.raises(SampleError, match="schema"):
            codec.decode_json(orjson.dumps(bad), name)


def _bounded(prop: dict) -> dict:
    alts = prop.get("anyOf", [prop])
    return next((a for a in alts if {"minimum", "maximum", "minItems"} & set(a)), {})


def _violate(example: dict, field: str, prop: dict) -> dict:
    """The example with one field just outside its declared bound."""
    bound = _bounded(prop)
    if "maximum" in bound:
        return {**example, field: bound["maximum"] + 1}
    if "minimum" in bound:
        return {**example, field: bound["minimum"] - 1}
    return {**example, field: [0.0] * (bound["minItems"] - 1)}


def test_bundled_schema_is_self_contained():
    text = json.dumps(schemas.bundled_schema("netrobot.PersonTrack"))
    assert "header.schema.json" not in text
    assert {"stamp_ns", "frame_id", "source", "seq"} <= set(
        schemas.bundled_schema("netrobot.PersonTrack")["required"]
    )


def test_encoding_carries_schema_name():
    assert codec.encoding_for("netrobot.PersonTrack") == "application/json;netrobot.PersonTrack"
    assert codec.split_encoding("application/octet-stream;netrobot.DepthFrame") == (
        "application/octet-stream",
        "netrobot.DepthFrame",
    )
