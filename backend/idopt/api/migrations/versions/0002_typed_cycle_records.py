"""Cycle records in the typed layout of ``idopt.engine.record`` (no table changes, data only).

Up to main 58fcff7 a stored cycle record was one flat mapping: the policy's figures at the top
level (``total_modifier``, ``candidates``, ``expected_cost``, ``alphas``, ``alpha``,
``applied_candidate``; ``u_band`` stays there) and the simulated plant's truth as ``*_true`` keys. Now they are nested:
``policy`` (with its ``kind``), ``truth`` and ``optimum``. The engine state moved the plant's
state into ``plant`` and the shutdown/maintenance state into ``operation``. This revision
rewrites every stored record, engine state and cycle stream message; nothing else changes.
The conversion is written out here (not imported) so that the revision keeps meaning the same
when the code moves on.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-16
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None

POLICY_KEYS = {
    "baseline": ("total_modifier", "candidates", "applied_candidate"),
    "ecm": ("candidates", "expected_cost", "applied_candidate"),
    "jsdr": ("alphas", "alpha"),
}
ALL_POLICY_KEYS = frozenset(k for keys in POLICY_KEYS.values() for k in keys)  # u_band stays at the top
TRUTH_KEYS = {
    "y_true": "y",
    "phi_true": "phi",
    "constraint_margins_true": "constraint_margins",
    "production_true": "production",
}
OPTIMUM_KEYS = ("u_optimum", "phi_optimum")
#: what the live stream leaves out of the policy's figures (as NOT_STREAMED did then and does now)
POLICY_NOT_STREAMED = frozenset({"alphas", "expected_cost", "total_modifier"})


def record_v2(old: dict[str, Any], algorithm: str) -> dict[str, Any]:
    """A flat record of 58fcff7 in the typed layout (a record already in it is returned as it is)."""
    if any(k in old for k in ("policy", "truth", "optimum")) or not any(
        k in old for k in (*ALL_POLICY_KEYS, *TRUTH_KEYS, *OPTIMUM_KEYS)
    ):  # already typed, or nothing to move
        return old
    new = {k: v for k, v in old.items() if k not in ALL_POLICY_KEYS and k not in TRUTH_KEYS and k not in OPTIMUM_KEYS}
    keys = POLICY_KEYS.get(algorithm, ())
    if any(k in old for k in keys):
        new["policy"] = {"kind": algorithm, **{k: old[k] for k in keys if k in old}}
    if "phi_true" in old:
        new["truth"] = {
            "state": old.get("true_state"),
            "health": {},
            **{TRUTH_KEYS[k]: old[k] for k in TRUTH_KEYS if k in old},
        }
    if "u_optimum" in old and "phi_optimum" in old:
        new["optimum"] = {"u": old["u_optimum"], "phi": old["phi_optimum"]}
    return new


def streamed_v2(data: dict[str, Any], algorithm: str) -> dict[str, Any]:
    new = record_v2(data, algorithm)
    if new is not data and isinstance(new.get("policy"), dict):
        new["policy"] = {k: v for k, v in new["policy"].items() if k not in POLICY_NOT_STREAMED}
    return new


def state_v2(old: dict[str, Any]) -> dict[str, Any]:
    if "operation" in old or "status" not in old:
        return old
    new = {k: v for k, v in old.items() if k not in ("plant_x", "status", "shutdown_cycles")}
    new["plant"] = {"x": old["plant_x"]} if old.get("plant_x") is not None else {}
    new["operation"] = {**old["status"], "shutdown_cycles": list(old.get("shutdown_cycles", []))}
    return new


def upgrade() -> None:
    bind = op.get_bind()
    meta = sa.MetaData()
    runs = sa.Table("runs", meta, sa.Column("id", sa.Integer), sa.Column("algorithm", sa.String))
    cycles = sa.Table(
        "cycles",
        meta,
        sa.Column("run_id", sa.Integer),
        sa.Column("cycle", sa.Integer),
        sa.Column("record", sa.JSON),
        sa.Column("state", sa.JSON),
    )
    messages = sa.Table(
        "messages", meta, sa.Column("run_id", sa.Integer), sa.Column("seq", sa.Integer), sa.Column("payload", sa.JSON)
    )
    algorithm = dict(bind.execute(sa.select(runs.c.id, runs.c.algorithm)).all())
    for run_id, cycle, record, state in bind.execute(sa.select(cycles)).all():
        new_record, new_state = record_v2(record, algorithm[run_id]), state_v2(state)
        if new_record is not record or new_state is not state:
            bind.execute(
                cycles.update()
                .where(cycles.c.run_id == run_id, cycles.c.cycle == cycle)
                .values(record=new_record, state=new_state)
            )
    for run_id, seq, payload in bind.execute(sa.select(messages)).all():
        if payload.get("type") == "cycle" and isinstance(payload.get("data"), dict):
            data = streamed_v2(payload["data"], algorithm[run_id])
            if data is not payload["data"]:
                bind.execute(
                    messages.update()
                    .where(messages.c.run_id == run_id, messages.c.seq == seq)
                    .values(payload={**payload, "data": data})
                )


def downgrade() -> None:
    raise NotImplementedError("records in the typed layout are not converted back")
