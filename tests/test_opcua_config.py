"""The OPC UA connection's configuration and the setpoint limits (no server needed)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from idopt import load_scenario
from idopt.cases import get_case_class
from idopt.plant.opcua import OpcUaConnection, PlantConnection, SetpointLimit, limit_setpoints, standard_node_map

CSTR = get_case_class("cstr").from_parameters(load_scenario("cstr_paper").plant)
SUBSEA = get_case_class("subsea").from_parameters(load_scenario("subsea_paper").plant)


def test_limits_bound_the_range_then_the_rate():
    inputs = SUBSEA.inputs  # v_ch in [0.5, 1], N in [0.75, 1.05]
    limits = {"v_ch": SetpointLimit(max_step=0.05), "N": SetpointLimit(upper=1.0)}
    out = limit_setpoints(inputs, limits, np.array([0.7, 0.9]), np.array([0.9, 1.2]))
    assert out.values.tolist() == pytest.approx([0.75, 1.0])
    assert out.limited == {"v_ch": "rate limit 0.05 per write", "N": "upper limit 1"}
    inside = limit_setpoints(inputs, limits, np.array([0.7, 0.9]), np.array([0.72, 0.95]))
    assert inside.values.tolist() == [0.72, 0.95] and inside.limited == {}
    below = limit_setpoints(inputs, {}, np.array([0.7, 0.9]), np.array([0.1, 0.9]))  # the case's bounds apply
    assert below.values[0] == 0.5 and below.limited == {"v_ch": "lower limit 0.5"}
    outside = limit_setpoints(
        inputs, {"v_ch": SetpointLimit(max_step=0.05)}, np.array([0.3, 0.9]), np.array([0.6, 0.9])
    )  # a setpoint out of range moves back by at most max_step
    assert outside.values[0] == pytest.approx(0.35)


def test_a_node_map_is_checked_against_the_case():
    good = standard_node_map(SUBSEA)
    assert good.problems(SUBSEA) == []
    assert standard_node_map(SUBSEA, probe_step={"v_ch": 0.01, "N": 0.01}).problems(SUBSEA) == []
    data = good.model_dump()
    data["outputs"].pop("W_p")
    data["inputs"]["Q"] = data["inputs"]["N"]
    data["gradient"]["P_co"].pop("N")
    problems = dict(type(good).model_validate(data).problems(SUBSEA))
    assert problems == {
        ("inputs", "Q"): "unknown; expected one of ['v_ch', 'N']",
        ("outputs", "W_p"): "missing",
        ("gradient", "P_co", "N"): "missing",
    }
    with pytest.raises(ValidationError, match="give exactly one of 'gradient' or 'probes'"):
        type(good).model_validate({**good.model_dump(), "probes": {}})


def test_a_connection_names_each_bad_field():
    with pytest.raises(ValidationError, match="is not an OPC UA node id"):
        OpcUaConnection.model_validate(
            {
                "endpoint": "opc.tcp://h:4840",
                "nodes": {"cycle": "ns=2;q=nope", "inputs": {}, "outputs": {}, "gradient": {}},
            }
        )
    with pytest.raises(ValidationError, match="endpoint"):
        OpcUaConnection.model_validate({"endpoint": "http://h:4840"})
    conn = OpcUaConnection.model_validate(
        {"endpoint": "opc.tcp://h:4840", "limits": {"F2": {}, "F1": {"lower": 5, "upper": 4}}, "validity": {"Cx": {}}}
    )
    assert dict(conn.problems(CSTR)) == {
        ("limits", "F2"): "unknown input; expected one of ['F1']",
        ("limits", "F1"): "lower is above upper",
        ("validity", "Cx"): "unknown output; expected one of ['Cb', 'Cc', 'Cd']",
    }


def test_the_readme_node_maps_fit_their_cases():
    """The README's example of each case study is a valid connection for that case."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```yaml\n(plant:\n  opcua:\n.*?)```", text, re.S)
    assert len(blocks) == 2
    for block, case in zip(blocks, (CSTR, SUBSEA), strict=True):
        connection = PlantConnection.model_validate(yaml.safe_load(block)["plant"]).opcua
        assert connection.problems(case) == []
        assert connection.nodes is not None and connection.nodes.truth is None  # a real plant
