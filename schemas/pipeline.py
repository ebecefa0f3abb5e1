"""The pipeline spec: what a navflow YAML graph may contain.

Exported as JSON Schema (``navflow schema``) to ``schemas/pipeline.schema.json``, which pipeline
files reference on their first line for editor completion::

    # yaml-language-server: $schema=../schemas/pipeline.schema.json
"""

from __future__ import annotations

import json
from pathlib import Path
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from schemas.numbers import non_finite_number

SCHEMA_PATH = Path(__file__).with_name("pipeline.schema.json")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class NodeSpec(_Strict):
    """One node of the graph."""

    plugin: str = Field(description="registered plugin name (see `navflow plugins`)")
    params: dict[str, Any] = Field(default_factory=dict, description="values for the plugin's Params model")
    inputs: dict[str, str] = Field(
        default_factory=dict, description="input port -> 'node/output_port' of the producer"
    )
    host: str | None = Field(None, description="host this node runs on (a key of `hosts`); default: the first declared host")
    description: str = ""


class HostSpec(_Strict):
    """A machine (or process) that runs part of the pipeline under the zenoh executor."""

    listen: list[str] = Field(default_factory=list, description="zenoh endpoints to listen on, e.g. tcp/127.0.0.1:7447")
    connect: list[str] = Field(default_factory=list, description="zenoh endpoints of peers to connect to")
    zenoh_config: str | None = Field(None, description="path to a zenoh JSON5 config file (validated before use)")
    multicast_scouting: bool = Field(False, description="enable zenoh multicast scouting (off by default)")
    description: str = ""


class ClockSpec(_Strict):
    """The lockstep executor's logical clock."""

    # bounded so that a tick is a whole, finite number of nanoseconds: 1e-6 Hz is a tick every 11.6 days,
    # 1e9 Hz one every ns (above it the lockstep tick rounds to 0 ns and the clock stops)
    rate_hz: float = Field(10.0, ge=1e-6, le=1e9, description="ticks per second of logical (sim) time")

    @field_validator("rate_hz", mode="before")
    @classmethod
    def _not_nan(cls, v: Any) -> Any:
        # a NaN failed its bound as "should be less than or equal to 1000000000 (got nan)"; in the
        # params check's words (nav_core.plugin.PluginParams)
        x = non_finite_number(v)
        if x is not None and x != x:
            raise ValueError("NaN is not a number a clock rate can take")
        return v


class PipelineSpec(_Strict):
    """A navflow pipeline: nodes wired by typed ports, a robot profile, optional host placement.

    Top-level keys starting with ``x-`` are ignored (as in Docker Compose): a place for YAML anchors
    that nodes merge, e.g. ``x-gap: &gap {split_gap_px: 3}`` and ``params: {<<: *gap}``."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"patternProperties": {"^x-": {
        "description": "ignored: a place for YAML anchors (&name) that nodes merge with <<: *name"}}})

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description="pipeline name (used in zenoh keys)")
    description: str = ""
    robot: dict[str, Any] | str | None = Field(
        None,
        description="robot profile: a path to a profile YAML, or a mapping with `profile: path` plus overrides",
    )

    @field_validator("robot", mode="before")
    @classmethod
    def _robot_kind(cls, v: Any) -> Any:
        # one line instead of pydantic's one per union member ("robot.dict[str,any]: ..., robot.str: ...")
        if isinstance(v, Mapping) and not isinstance(v, dict):
            return dict(v)
        if v is not None and not isinstance(v, (dict, str)):
            raise ValueError(f"must be a profile file path or a mapping (profile: path plus overrides), "
                             f"not {type(v).__name__}")
        return v
    executor: Literal["lockstep", "realtime", "zenoh"] = Field(
        "lockstep", description="default executor (the CLI may override it)"
    )
    clock: ClockSpec = Field(default_factory=ClockSpec)
    dispatch: Literal["inline", "threads"] = Field(
        "inline",
        description="real-time executor: 'inline' runs an idle consumer on its producer's thread (lowest hop "
        "latency); 'threads' always hands messages to the consumer's own thread",
    )
    hosts: dict[str, HostSpec] = Field(default_factory=dict)
    nodes: dict[str, NodeSpec] = Field(description="node id -> node")


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a pipeline *file*, for editors (``$schema`` on a file's first line).

    A file may be a whole pipeline or a part of one: a file that ``include:``s another, an
    ``--overlay``, a params fragment. So no key is required here, and a node or an input may be
    ``null`` (which removes what an included file gave it). Names, types, enums and unknown keys
    are still checked. ``navflow check`` validates the merged pipeline against
    :class:`PipelineSpec` itself, with its required keys, the wiring and every node's params.
    """
    schema = PipelineSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "navflow pipeline"
    schema["description"] = (
        "A navflow pipeline file: a whole pipeline, or a part of one merged with others through include: or "
        "--overlay (no key is required in a part; null removes what an included file set). `navflow check` "
        "validates the merged pipeline, with its required keys, wiring and params.")
    schema.pop("required", None)
    props = schema.setdefault("properties", {})
    props["include"] = {"type": "array", "items": {"type": "string"}, "description": "YAML files merged under this one"}
    node = schema["$defs"]["NodeSpec"]
    node.pop("required", None)
    inputs = node["properties"]["inputs"]
    inputs["additionalProperties"] = {"anyOf": [inputs["additionalProperties"], {"type": "null"}]}
    nodes = props["nodes"]
    nodes["additionalProperties"] = {"anyOf": [nodes["additionalProperties"], {"type": "null"}]}
    return schema


def json_schema_text() -> str:
    return json.dumps(json_schema(), indent=2, sort_keys=True) + "\n"
