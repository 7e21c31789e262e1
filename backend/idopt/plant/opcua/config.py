"""The connection of a run to a plant's OPC UA server: endpoint, mode, security, node map, setpoint
limits, measurement validity and timing (pydantic; the same in a YAML file, a REST body or Python).

A node id is a string in the OPC UA text form: ``ns=2;s=Plant.Outputs.Cb``, ``i=2258``, or with
the namespace URI instead of its index, ``nsu=urn:idopt:plant;s=Plant.Outputs.Cb`` (resolved at
connect, so the map survives a server that numbers its namespaces differently).
"""

from __future__ import annotations

import os
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Literal

from asyncua import ua
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from idopt.errors import InvalidInput, Loc
from idopt.plant.recorded import Signature

#: the namespace of ``idopt plant-server``'s nodes
PLANT_NAMESPACE = "urn:idopt:plant"


def _node_id(text: str) -> str:
    try:
        ua.NodeId.from_string(text)
    except Exception:  # asyncua raises UaStringParsingError, ValueError or KeyError by the kind of mistake
        raise ValueError(
            f"{text!r} is not an OPC UA node id (e.g. 'ns=2;s=Plant.F1', 'nsu=<uri>;s=...', 'i=2258')"
        ) from None
    return text


NodeId = Annotated[
    str,
    Field(min_length=1, max_length=512, examples=["nsu=urn:idopt:plant;s=Plant.Outputs.Cb"]),
    AfterValidator(_node_id),
]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Mode(StrEnum):
    #: read each cycle, publish the recommendation; never write a setpoint
    advisory = "advisory"
    #: write a recommendation to the setpoints only after an operator approves it
    supervised = "supervised"


class InputNodes(Strict):
    """The nodes of one manipulated input."""

    setpoint: NodeId = Field(description="the setpoint the plant runs at (written after an approval)")
    applied: NodeId | None = Field(
        default=None, description="the input at which the cycle ran (a measured value); default: the setpoint's value"
    )
    recommendation: NodeId | None = Field(default=None, description="where the recommended input is published")


class ProbeNodes(Strict):
    """The probe measurements of one input: the outputs at u + h e_j and u - h e_j."""

    plus: dict[str, NodeId]
    minus: dict[str, NodeId]
    step: float = Field(gt=0, description="the probe step h, in the input's unit")


class NodeMap(Strict):
    """Where each quantity of a steady-state cycle is on the server.

    Give the plant's gradient estimate (``gradient``) or its probe measurements (``probes``; the
    central difference is then taken here), not both.
    """

    cycle: NodeId = Field(description="integer counter of the plant's steady-state cycles")
    steady: NodeId | None = Field(default=None, description="Boolean: the plant is at steady state")
    inputs: dict[str, InputNodes]
    outputs: dict[str, NodeId]
    gradient: dict[str, dict[str, NodeId]] | None = Field(default=None, description="{output: {input: node}}")
    probes: dict[str, ProbeNodes] | None = Field(default=None, description="{input: probe nodes}")
    disturbances: dict[str, NodeId] = Field(
        default_factory=dict, description="known disturbances; one left out follows the case's schedule"
    )
    identified: NodeId | None = Field(default=None, description="String node: the identified model is published")
    recommendation_cycle: NodeId | None = Field(
        default=None, description="integer node: the cycle of the published recommendation"
    )
    truth: NodeId | None = Field(
        default=None,
        description="a simulated plant's noise-free facts (a JSON string node of idopt plant-server): scored economics",
    )

    @model_validator(mode="after")
    def _one_gradient_source(self) -> NodeMap:
        if (self.gradient is None) == (self.probes is None):
            raise ValueError("give exactly one of 'gradient' or 'probes'")
        return self

    def problems(self, case: Signature) -> list[tuple[Loc, str]]:
        """What does not fit ``case``: every missing or unknown variable, by its field."""
        out: list[tuple[Loc, str]] = []
        ins, outs = case.input_names, case.output_names

        def same(loc: Loc, given, known: list[str]) -> None:
            out.extend(((*loc, n), "missing") for n in known if n not in given)
            out.extend(((*loc, n), f"unknown; expected one of {known}") for n in given if n not in known)

        same(("inputs",), self.inputs, ins)
        same(("outputs",), self.outputs, outs)
        if self.gradient is not None:
            same(("gradient",), self.gradient, outs)
            for o, row in self.gradient.items():
                same(("gradient", o), row, ins)
        if self.probes is not None:
            same(("probes",), self.probes, ins)
            for i, p in self.probes.items():
                same(("probes", i, "plus"), p.plus, outs)
                same(("probes", i, "minus"), p.minus, outs)
        dist = case.disturbance_names
        out.extend(
            (("disturbances", d), f"unknown; expected one of {dist}") for d in self.disturbances if d not in dist
        )
        return out


class SetpointLimit(Strict):
    """What a write to one setpoint may do (the case's input bounds always apply as well)."""

    lower: float | None = None
    upper: float | None = None
    max_step: float | None = Field(
        default=None, gt=0, description="largest change of one write, in the input's unit (rate-of-change limit)"
    )


class Validity(Strict):
    """The range in which a measured value is used; outside it the cycle's data are refused."""

    lower: float | None = None
    upper: float | None = None


class Security(Strict):
    """Basic256Sha256 with the client's application certificate, the server's certificate pinned,
    and a user-name token whose password is read from an environment variable (never stored)."""

    policy: Literal["Basic256Sha256"] = "Basic256Sha256"
    mode: Literal["SignAndEncrypt", "Sign"] = "SignAndEncrypt"
    certificate: str = Field(description="the client's application certificate (DER or PEM file)")
    private_key: str = Field(description="its private key (PEM or DER file)")
    server_certificate: str = Field(
        description="the server's certificate (DER or PEM file): only this server is trusted"
    )
    application_uri: str = Field(
        default="urn:idopt:client", description="the client's application URI (the certificate's SAN URI)"
    )
    username: str | None = Field(default=None, description="user-name token; None: anonymous")
    password_env: str | None = Field(
        default=None,
        pattern=r"^[A-Za-z_][A-Za-z0-9_]*$",
        description="environment variable holding the user's password",
    )

    @model_validator(mode="after")
    def _password_with_user(self) -> Security:
        if (self.username is None) != (self.password_env is None):
            raise ValueError("give 'username' and 'password_env' together")
        return self

    def file_problems(self, folder: Path | None = None) -> list[tuple[Loc, str]]:
        """The security files that are not there (checked where the client runs); with ``folder``
        (the service's certificate folder), also those outside it, symbolic links followed (a
        request must not make the service open any file it names)."""
        out: list[tuple[Loc, str]] = []
        for name in ("certificate", "private_key", "server_certificate"):
            path = getattr(self, name)
            if folder is not None and not Path(path).resolve().is_relative_to(folder.resolve()):
                out.append(
                    (
                        ("security", name),
                        f"must lie inside the service's certificate folder {folder} (IDOPT_CERTIFICATE_DIR)",
                    )
                )
            elif not os.path.isfile(path):
                out.append((("security", name), f"file not found: {path}"))
        return out

    def password(self) -> str | None:
        """The user's password from its environment variable; InvalidInput when it is not set."""
        if self.password_env is None:
            return None
        value = os.environ.get(self.password_env)
        if value is None:
            raise InvalidInput(
                problems=[(("security", "password_env"), f"the environment variable {self.password_env} is not set")]
            )
        return value


class Timing(Strict):
    """Bounds on every wait, in seconds."""

    request_timeout: float = Field(default=5.0, gt=0, le=600, description="one request (connect, read, write)")
    publishing_interval: float = Field(default=0.05, gt=0, le=60, description="the subscription's interval")
    cycle_timeout: float = Field(
        default=3600.0, gt=0, le=86400 * 7, description="longest wait for the plant's next steady state before an alarm"
    )
    freshness: float = Field(
        default=2.0, gt=0, le=600, description="wait for every value of a cycle after its counter moved"
    )
    max_age: float = Field(
        default=0.0, ge=0, le=86400, description="a value older than its cycle's counter by more than this is stale"
    )
    reconnect_initial: float = Field(default=1.0, gt=0, le=600, description="first back-off after a fault")
    reconnect_max: float = Field(default=30.0, gt=0, le=3600, description="longest back-off")


class OpcUaConnection(Strict):
    """A run's plant over OPC UA (the ``plant.opcua`` field of a run)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "endpoint": "opc.tcp://127.0.0.1:4840/idopt/",
                    "mode": "supervised",
                    "limits": {"F1": {"max_step": 0.5}},
                }
            ]
        },
    )
    endpoint: str = Field(pattern=r"^opc\.tcp://[^\s]+$", max_length=512)
    mode: Mode = Mode.advisory
    security: Security | None = None
    nodes: NodeMap | None = Field(default=None, description="None: the node map of idopt plant-server")
    limits: dict[str, SetpointLimit] = Field(default_factory=dict, description="per input")
    validity: dict[str, Validity] = Field(
        default_factory=dict, description="per output; default: the node's EURange property"
    )
    timing: Timing = Field(default_factory=Timing)

    def node_map(self, case: Signature) -> NodeMap:
        """The node map (the standard one when none is given)."""
        return self.nodes if self.nodes is not None else standard_node_map(case)

    def problems(self, case: Signature) -> list[tuple[Loc, str]]:
        """What does not fit ``case``, by field (empty: the connection can be used for it)."""
        out = [(("nodes", *loc), msg) for loc, msg in self.node_map(case).problems(case)]
        out += [
            (("limits", n), f"unknown input; expected one of {case.input_names}")
            for n in self.limits
            if n not in case.input_names
        ]
        for n, lim in self.limits.items():
            if lim.lower is not None and lim.upper is not None and lim.lower > lim.upper:
                out.append((("limits", n), "lower is above upper"))
        out += [
            (("validity", n), f"unknown output; expected one of {case.output_names}")
            for n in self.validity
            if n not in case.output_names
        ]
        return out


class PlantConnection(Strict):
    """Where a run's plant is (the ``plant`` field of a run)."""

    opcua: OpcUaConnection


def node_name(*parts: str) -> str:
    """The string identifier of a node of ``idopt plant-server``: ``Plant.<part>.<part>``."""
    return ".".join(("Plant", *parts))


def standard_node_id(*parts: str) -> str:
    return f"nsu={PLANT_NAMESPACE};s={node_name(*parts)}"


def standard_node_map(case: Signature, probe_step: dict[str, float] | None = None, truth: bool = True) -> NodeMap:
    """The node map of ``idopt plant-server`` serving ``case``: the plant's gradient estimate, or
    with ``probe_step`` ({input: h}) its probe measurements; ``truth``: with the simulation's truth."""
    n = standard_node_id
    ins, outs = case.input_names, case.output_names
    probes = (
        None
        if probe_step is None
        else {
            i: ProbeNodes(
                plus={o: n("Probes", i, "Plus", o) for o in outs},
                minus={o: n("Probes", i, "Minus", o) for o in outs},
                step=probe_step[i],
            )
            for i in ins
        }
    )
    return NodeMap(
        cycle=n("CycleCounter"),
        steady=n("SteadyState"),
        inputs={
            i: InputNodes(
                setpoint=n("Setpoints", i), applied=n("AppliedInputs", i), recommendation=n("Recommendation", i)
            )
            for i in ins
        },
        outputs={o: n("Outputs", o) for o in outs},
        gradient=None if probes else {o: {i: n("Gradient", o, i) for i in ins} for o in outs},
        probes=probes,
        disturbances={d: n("Disturbances", d) for d in case.disturbance_names},
        identified=n("Recommendation", "Identified"),
        recommendation_cycle=n("Recommendation", "Cycle"),
        truth=n("Simulation", "Truth") if truth else None,
    )


__all__ = [
    "PLANT_NAMESPACE",
    "InputNodes",
    "Mode",
    "NodeMap",
    "OpcUaConnection",
    "PlantConnection",
    "ProbeNodes",
    "Security",
    "SetpointLimit",
    "Timing",
    "Validity",
    "node_name",
    "standard_node_id",
    "standard_node_map",
]
