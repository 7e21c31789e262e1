"""Defaults of every decision point, per method and per case (docs/method.md explains each).

Merge order, later wins: method preset, case preset for that method, the scenario file.
"""

from __future__ import annotations

import copy

METHOD_PRESETS: dict[str, dict] = {
    "paper": {
        "nlp_start": "model_states",
        "on_solver_failure": "hold",
        "baseline": {"total_modifier": "frobenius"},  # Eq. (7)
        "jsdr": {
            "divergence": "js_variational",  # Eq. (13) with a closed-form approximation
            "divergence_weight": 1.0,
            "cost_scale": "case",
            "modifier_sign": 1,
            "sensitivity_sign": 1,
            "output_bounds": True,
            "constraint_belief": 1e-3,
            "inputs": "shared",
            # Eq. (16): the alpha whose optimal regularized cost is least, over [0.05, 0.95].
            # V*(alpha) is concave, so the two ends decide: solving them is exact.
            "alpha": {"rule": "min_value", "values": [0.05, 0.95]},
        },
    },
    "as_coded": {
        "feedforward_disturbance": False,
        # every solve starts from the noise-free plant state (subsea.md 4, cstr.md 7 and 12)
        "nlp_start": "plant_state",
        "baseline": {"total_modifier": "squared"},
        "jsdr": {
            "divergence": "pairwise_kl",
            "divergence_weight": 1e-4,
            "cost_scale": 1.0,
            "modifier_sign": 1,
            "sensitivity_sign": 1,
            "output_bounds": False,
            "constraint_belief": 0.0,
            "inputs": "per_model",  # u_1 = u_m coupling rows: IPOPT's path, hence the local optimum
            "alpha": {"rule": "min_value", "strata": 10, "band_only": [0.0, 1.0]},
        },
    },
}

CASE_PRESETS: dict[str, dict[str, dict]] = {
    "cstr": {
        "paper": {
            "cycles": 50,
            "initial_input": {"F1": 8.0},  # Table 2
            "noise": {"sigma": 0.02},
            "probe_step": 0.75,
            "filters": {"k_eps": 0.5, "k_lambda": 0.5, "k_u": 0.25},
            "covariance": {"estimate": {"observations": 100}},  # "100 genuine independent observations"
            "plant": {"impurity": "measured_mean"},
        },
        "as_coded": {
            # the baseline and ECM code used whatever IPOPT returned; the JSDR code stopped (cstr.md 7, 13)
            "on_solver_failure": "apply_returned",
            "cycles": 50,
            "initial_input": {"F1": 10.0},
            "noise": {"sigma": 0.02},
            "probe_step": 0.75,
            "filters": {"k_eps": 0.5, "k_lambda": 0.5, "k_u": 0.25},
            "covariance": {"file": "reference:covariance_cstr.json"},
            "plant": {"impurity": "true_plant"},
            "jsdr": {"modifier_sign": -1, "sensitivity_sign": -1, "alpha": {"rule": "max_value"}},
        },
    },
    "subsea": {
        "paper": {
            "cycles": 220,
            "initial_input": {"v_ch": 0.8, "N": 0.9},
            "noise": {"sigma": 0.005, "relative": True},  # "0.5 % of the current value"
            "probe_step": 0.05,
            "filters": {"k_eps": 0.75, "k_lambda": 0.5, "k_u": 0.25},
            "covariance": {"estimate": {"observations": 100}},
            "belief": {"transition": {"kind": "left_to_right", "probability": 0.02}},
            "shutdown": {"model": "D2", "consecutive": 10},
            "maintenance": {"cycle": 220},
            "plant": {
                # Eq. (18): d = (k - 50) / (100 - 50), and likewise from D1 to D2.
                "degradation": [
                    {"cycles": [1, 50], "model": "H"},
                    {"cycles": [51, 100], "blend": ["H", "D1"], "weight": [0.02, 1.0]},
                    {"cycles": [101, 150], "model": "D1"},
                    {"cycles": [151, 200], "blend": ["D1", "D2"], "weight": [0.02, 1.0]},
                    {"cycles": [201, None], "model": "D2"},
                ],
                # "oscillates between 11 MPa and 12 MPa every 50 SS periods" (Fig. 8)
                "reservoir_pressure": {
                    "segments": [{"cycles": [1, 50], "value": 11.0}, {"cycles": [51, 100], "value": 12.0}],
                    "repeat_every": 100,
                },
            },
        },
        "as_coded": {
            # a failed NLP ended the original run with an error (subsea.md 4)
            "on_solver_failure": "stop",
            "cycles": 250,
            "initial_input": {"v_ch": 0.8, "N": 0.9},
            "noise": {"sigma": 0.01},
            "probe_step": 0.05,
            "filters": {"k_eps": 0.75, "k_lambda": 0.5, "k_u": 0.25},
            "covariance": {"file": "reference:covariance_subsea.json"},
            "belief": {"floor": 0.001, "skip": {"threshold": 1e-7, "scale": 50.0}},
            "shutdown": {"model": "D2", "consecutive": 10},
            "plant": {
                # The schedule as run: thresholds 51/101/151/201 with the older (k-30)/30 and
                # (k-90)/30 blend factors, which extrapolate beyond D1 and far beyond D2.
                "degradation": [
                    {"cycles": [1, 50], "model": "H"},
                    {"cycles": [51, 100], "blend": ["H", "D1"], "weight": [0.7, 2.3333333333333335]},
                    {"cycles": [101, 150], "model": "D1"},
                    {"cycles": [151, 200], "blend": ["D1", "D2"], "weight": [2.033333333333333, 3.6666666666666665]},
                    {"cycles": [201, None], "model": "D2"},
                ],
                # MATLAB square(0.1 k): period 20 pi cycles
                "reservoir_pressure": {
                    "segments": [
                        {"cycles": [1, 31], "value": 11.0},
                        {"cycles": [32, 62], "value": 12.0},
                        {"cycles": [63, 94], "value": 11.0},
                        {"cycles": [95, 125], "value": 12.0},
                        {"cycles": [126, 157], "value": 11.0},
                        {"cycles": [158, 188], "value": 12.0},
                        {"cycles": [189, 219], "value": 11.0},
                        {"cycles": [220, 251], "value": 12.0},
                    ]
                },
            },
        },
    },
}


#: mappings that a scenario replaces whole (their fields are alternatives, not refinements)
REPLACED_WHOLE = frozenset({"covariance"})


def deep_merge(base: dict, override: dict) -> dict:
    """``override`` on top of ``base``, recursively for nested mappings; inputs are not changed."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and key not in REPLACED_WHOLE:
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def preset(case: str, method: str) -> dict:
    """The merged defaults of a case and method."""
    return deep_merge(METHOD_PRESETS.get(method, {}), CASE_PRESETS.get(case, {}).get(method, {}))
