"""The Zenoh payload schema: what a gateway writes and what the monitor, the health check and
any other reader take, one typed and versioned definition for both ends.

Each payload is a JSON object (``application/json``) of one of the structs below;
``docs/zenoh-payload.md`` is generated from them (``railobs-gateway schema``). A reader
decodes through :func:`decode`, which refuses a payload of another schema version, a missing
field, a field of the wrong type and a number out of range, each with its reason. Fields a
reader does not know are ignored, so a field added within a version breaks no reader.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, NamedTuple

import msgspec

from railobs_gateway.keys import is_estimate, is_info, is_status

SCHEMA_VERSION = 1
"""Bumped when a field is removed or changes its meaning; a reader refuses other versions."""

Names = list[str]


class EstimatePayload(msgspec.Struct, kw_only=True, frozen=True):
    """``<base>/est/<observer>``: one observer's estimates at one tick."""

    version: Annotated[int, msgspec.Meta(description="schema version")]
    t_s: Annotated[float, msgspec.Meta(description="plant time of the tick, s")]
    seq: Annotated[int, msgspec.Meta(description="publication count, 1 upwards; a gap is loss")]
    observer: Annotated[str, msgspec.Meta(description="the observer's registry name")]
    health: Annotated[int, msgspec.Meta(description="the observer's health bits")]
    values: Annotated[
        dict[str, float | None],
        msgspec.Meta(description="each estimate; null where it is not valid"),
    ]
    valid: Annotated[dict[str, bool], msgspec.Meta(description="each estimate's valid flag")]
    std: Annotated[
        dict[str, float | None],
        msgspec.Meta(description="each estimate's sigma, also where not valid; null: unknown"),
    ]
    units: Annotated[dict[str, str], msgspec.Meta(description="each estimate's unit")]


class LoopStatus(msgspec.Struct, kw_only=True, frozen=True):
    """The fixed-rate loop's timing."""

    rate_hz: Annotated[float, msgspec.Meta(description="loop rate, Hz")]
    overruns: Annotated[int, msgspec.Meta(description="ticks that started a period late")]
    last_lateness_us: Annotated[float, msgspec.Meta(description="the last tick's lateness, µs")]


class CountersPayload(msgspec.Struct, kw_only=True, frozen=True):
    """What the gateway counted: ``received = used + commands + ignored + sum(rejected)``."""

    received: Annotated[int, msgspec.Meta(description="frames received")]
    used: Annotated[int, msgspec.Meta(description="frames whose values went to the store")]
    commands: Annotated[int, msgspec.Meta(description="commands obeyed")]
    ignored: Annotated[int, msgspec.Meta(description="good frames of no channel of this plant")]
    rejected: Annotated[dict[str, int], msgspec.Meta(description="frames refused, by reason")]
    ticks: Annotated[int, msgspec.Meta(description="loop ticks")]
    overruns: Annotated[int, msgspec.Meta(description="loop overruns")]
    can_published: Annotated[int, msgspec.Meta(description="frames sent on CAN")]
    can_send_failures: Annotated[int, msgspec.Meta(description="frames the bus refused")]
    can_dropped: Annotated[int, msgspec.Meta(description="frames the CAN queue had no room for")]
    can_late: Annotated[int, msgspec.Meta(description="frames not sent as too late")]
    zenoh_published: Annotated[int, msgspec.Meta(description="Zenoh samples put")]
    zenoh_dropped: Annotated[int, msgspec.Meta(description="samples the Zenoh queue dropped")]
    kernel_dropped: Annotated[
        int | None, msgspec.Meta(description="frames the kernel dropped; null: not told")
    ]
    implausible_samples: Annotated[
        int, msgspec.Meta(description="speeds left out as faster than the plant can move")
    ]


class StatusPayload(msgspec.Struct, kw_only=True, frozen=True):
    """``<base>/status``: the gateway's health, inputs, loop and counters."""

    version: Annotated[int, msgspec.Meta(description="schema version")]
    t_s: Annotated[float, msgspec.Meta(description="wall seconds since the loop started")]
    seq: Annotated[
        int, msgspec.Meta(description="status publication count, 1 upwards (0: a query's answer)")
    ]
    primary: Annotated[str, msgspec.Meta(description="the observer whose estimates go on CAN")]
    observers: Annotated[Names, msgspec.Meta(description="every observer, in config order")]
    health: Annotated[dict[str, int], msgspec.Meta(description="each observer's health bits")]
    stale_inputs: Annotated[Names, msgspec.Meta(description="input frames overdue now")]
    foreign_sender: Annotated[bool, msgspec.Meta(description="another node on our outputs")]
    kernel_drops: Annotated[bool, msgspec.Meta(description="the kernel dropped frames lately")]
    input_conflicts: Annotated[Names, msgspec.Meta(description="inputs a second sender follows")]
    implausible_inputs: Annotated[
        Names, msgspec.Meta(description="inputs with a speed faster than the plant can move")
    ]
    loop: LoopStatus
    counters: CountersPayload


class InfoPayload(msgspec.Struct, kw_only=True, frozen=True):
    """``<base>/info`` (the queryable's answer): the configuration and the status."""

    version: Annotated[int, msgspec.Meta(description="schema version")]
    config: Annotated[dict[str, Any], msgspec.Meta(description="the gateway's configuration")]
    status: StatusPayload


Payload = EstimatePayload | StatusPayload | InfoPayload


class EstimateSample(NamedTuple):
    """One observer's estimates at one tick as the tick leaves them (plain lists), made into
    an :class:`EstimatePayload` by :meth:`payload` off the loop's thread: the payload took
    ~50 µs of the tick for ekf-mu's 22 estimates (``docs/performance.md``'s host), the
    sample takes a few."""

    t_s: float
    seq: int
    observer: str
    health: int
    names: tuple[str, ...]
    values: list[float]
    valid: list[bool]
    std: list[float]
    units: dict[str, str]

    def payload(self) -> EstimatePayload:
        """An invalid or non-finite value is ``null``; a non-finite sigma too (unknown)."""
        names = self.names
        return EstimatePayload(
            version=SCHEMA_VERSION,
            t_s=self.t_s,
            seq=self.seq,
            observer=self.observer,
            health=self.health,
            values={
                n: (v if ok and math.isfinite(v) else None)
                for n, v, ok in zip(names, self.values, self.valid, strict=True)
            },
            valid=dict(zip(names, map(bool, self.valid), strict=True)),
            std={
                n: (sigma if math.isfinite(sigma) else None)
                for n, sigma in zip(names, self.std, strict=True)
            },
            units=self.units,
        )


_ENCODER = msgspec.json.Encoder()


class PayloadError(ValueError):
    """A sample that is not what a gateway publishes on its key."""


def encode(payload: Payload) -> bytes:
    return _ENCODER.encode(payload)


def _type_of(key: str) -> type[Payload] | None:
    if is_estimate(key):
        return EstimatePayload
    if is_status(key):
        return StatusPayload
    if is_info(key):
        return InfoPayload
    return None


def decode(key: str, data: bytes) -> Payload | None:
    """The payload a gateway publishes on ``key``; None for a key that carries none of them.

    Raises :class:`PayloadError` for anything else: not JSON, another schema version, a
    missing or mistyped field, a number out of a float's range (JSON has no NaN)."""
    kind = _type_of(key)
    if kind is None:
        return None
    try:
        version = msgspec.json.decode(data, type=_Versioned).version
        if version != SCHEMA_VERSION:
            raise PayloadError(f"schema version {version}; this reader takes {SCHEMA_VERSION}")
        payload = msgspec.json.decode(data, type=kind)
    except msgspec.DecodeError as error:  # ValidationError is one
        raise PayloadError(str(error)) from None
    return payload


class _Versioned(msgspec.Struct):
    version: int


def json_schema() -> dict[str, Any]:
    """The JSON Schema of the payloads a gateway publishes, one a sample; which one a sample
    is follows from its key (``est/<observer>``, ``status``, ``info``), not from a field."""
    roots, definitions = msgspec.json.schema_components(
        (EstimatePayload, StatusPayload, InfoPayload), ref_template="#/$defs/{name}"
    )
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": f"railobs gateway Zenoh payloads, schema version {SCHEMA_VERSION}",
        "anyOf": list(roots),
        "$defs": definitions,
    }


def schema_markdown() -> str:
    """``docs/zenoh-payload.md``: every struct's fields, types and meanings."""
    lines = [
        "# Zenoh payloads",
        "",
        "Generated by `railobs-gateway schema` from `railobs_gateway/payload.py`; do not edit.",
        "",
        f"Schema version {SCHEMA_VERSION}. Every payload is a JSON object encoded",
        "`application/json`. A reader refuses another version; fields it does not know",
        "are ignored. `railobs-gateway schema --json` prints the JSON Schema.",
    ]
    for struct in (EstimatePayload, StatusPayload, LoopStatus, CountersPayload, InfoPayload):
        lines += ["", f"## {struct.__name__}", "", (struct.__doc__ or "").strip(), ""]
        lines += ["| field | type | meaning |", "|---|---|---|"]
        schema = msgspec.json.schema(struct)["$defs"][struct.__name__]["properties"]
        for name, spec in schema.items():
            lines.append(f"| `{name}` | {_type_name(spec)} | {spec.get('description', '')} |")
    return "\n".join(lines) + "\n"


def _type_name(spec: dict[str, Any]) -> str:
    if "$ref" in spec:
        return f"[{spec['$ref'].rsplit('/', 1)[-1]}](#{spec['$ref'].rsplit('/', 1)[-1].lower()})"
    if "anyOf" in spec:
        return " or ".join(_type_name(s) for s in spec["anyOf"])
    kind = str(spec.get("type", "any"))
    if kind == "object" and "additionalProperties" in spec:
        return f"object of {_type_name(spec['additionalProperties'])}"
    if kind == "array":
        return f"array of {_type_name(spec['items'])}"
    return kind
