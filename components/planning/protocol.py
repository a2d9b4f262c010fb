"""The planning protocols: named presets of the `PlannerConfig` fields that decide how a
planning experiment is run and scored, so one sweep can run the paper's planning experiment
both as the authors' code ran it and as this project runs it, on the same problems and models.

`simulation` (the default, ours): SST samples pushes uniformly over the push bounds, plans at
most `PAPER_HORIZON` pushes deep, and every plan is executed in MuJoCo on the finite table
with the obstacles as bodies; a push is invalid when the object passes through an invalid
pose or touches an obstacle on the way (`swept`). One SST call per problem (`bounded`): a
problem with no exact plan in its budget is a plan failure. The edge task plans to the target
yaw nearer the start's; starts inside the goal are redrawn; repetition r pairs learning seed r
with problem set r.

`authors` (as the authors' planning scripts run it): SST's pushes are the dataset's pool pushes
that the model was not trained on (`predef_controls=1`), and a plan is scored by composing each
pool push's recorded effect from the start (`execution: lookup`), judging validity on the end
state of each push only. A problem is re-solved with fresh seeds until SST returns an exact
plan (`resolve`; our cap `resolve_attempts` is a safety net, and the problems that reach it are
counted). No planning horizon and no open-loop budget. The edge target yaw follows their
signed-difference rule (`geometry.authors_yaw`); starts inside the goal are kept (a success
at step 0); every repetition uses the first learning seed's model on the same starts, only
SST's seed varying. Their simulator stepped at 0.005 s (our `SimConfig.timestep`). Ours
beside theirs, not part of it: each exact first plan is also run in MuJoCo (`rescore:
simulate`), so the same plans are scored both ways, problem by problem.

Closed loop is the paper's text under both: after every push that leaves the object valid and
outside the goal, replan from the measured pose within `replan_time`; more than `max_pushes`
pushes, a collision or falling off the table is irrecoverable (`components.evaluation`).
"""

from __future__ import annotations

from typing import Any, Literal

ProtocolName = Literal["simulation", "authors"]
PROTOCOLS: tuple[str, ...] = ("simulation", "authors")
PAPER_HORIZON = 10  # the paper's closed-loop horizon of 10 pushes

# the fields a protocol sets, with their values; `simulation` holds PlannerConfig's defaults
PRESETS: dict[str, dict[str, Any]] = {
    "simulation": {"controls": "random", "execution": "simulate", "validity": "swept", "plan_failures": "bounded",
                   "target_yaw": "nearer", "redraw_starts_in_goal": True, "horizon": PAPER_HORIZON,
                   "open_loop_pushes": None, "repetition_seeds": "independent", "rescore": "none"},
    "authors": {"controls": "pool", "execution": "lookup", "validity": "end_state", "plan_failures": "resolve",
                "target_yaw": "authors", "redraw_starts_in_goal": False, "horizon": None,
                "open_loop_pushes": None, "repetition_seeds": "authors", "rescore": "simulate"},
}
PROTOCOL_FIELDS: tuple[str, ...] = tuple(PRESETS["simulation"])


def protocol_settings(name: str) -> dict[str, Any]:
    """The planner fields protocol `name` sets (a ValueError naming the known ones otherwise)."""
    if name not in PRESETS:
        raise ValueError(f"unknown planning protocol {name!r}; known: {', '.join(PROTOCOLS)}")
    return {"protocol": name, **PRESETS[name]}
