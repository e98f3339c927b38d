"""The payload reference in ``docs/`` is the schema the code holds, and the JSON Schema names
every field a gateway writes."""

import json
from pathlib import Path

import pytest

from railobs_gateway.cli import main
from railobs_gateway.keys import estimate_key
from railobs_gateway.payload import (
    EstimatePayload,
    EstimateSample,
    InfoPayload,
    StatusPayload,
    decode,
    encode,
    json_schema,
    schema_markdown,
)

DOC = Path(__file__).parents[2] / "docs" / "zenoh-payload.md"
ESTIMATE_KEY = estimate_key("railobs/rig/gear1", "ekf-mu")


def test_the_payload_reference_is_generated_from_the_schema() -> None:
    # on failure: railobs-gateway schema -o docs/zenoh-payload.md
    assert DOC.read_text(encoding="utf-8") == schema_markdown()


def test_the_reference_lists_every_field_of_every_payload() -> None:
    text = schema_markdown()
    for struct in (EstimatePayload, StatusPayload, InfoPayload):
        assert f"## {struct.__name__}" in text
        for field in struct.__struct_fields__:
            assert f"| `{field}` |" in text


def test_the_json_schema_requires_every_field_a_gateway_writes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["schema", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json_schema()
    for struct in (EstimatePayload, StatusPayload, InfoPayload):
        definition = printed["$defs"][struct.__name__]
        assert set(definition["required"]) == set(struct.__struct_fields__)
    assert {"$ref": "#/$defs/StatusPayload"} in printed["anyOf"]


def test_an_estimate_sample_becomes_the_payload_a_reader_decodes() -> None:
    sample = EstimateSample(
        t_s=1.5, seq=7, observer="ekf-mu", health=4, names=("a", "b", "c"),
        values=[1.0, float("nan"), 3.0], valid=[True, True, False],
        std=[0.1, 0.2, float("inf")], units={"a": "m/s", "b": "N", "c": "1"},
    )  # fmt: skip
    payload = decode(ESTIMATE_KEY, encode(sample.payload()))
    assert isinstance(payload, EstimatePayload)
    assert payload.values == {"a": 1.0, "b": None, "c": None}  # NaN and not valid: null
    assert payload.valid == {"a": True, "b": True, "c": False}
    assert payload.std == {"a": 0.1, "b": 0.2, "c": None}  # unknown: null
    assert (payload.t_s, payload.seq, payload.observer, payload.health) == (1.5, 7, "ekf-mu", 4)
