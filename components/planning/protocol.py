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
simulate`), so the same plans are scored both ways, problem by problem. Their small settings
too: a plan runs to its end even past the goal (`stop_at_goal: false`: success is the goal
reached at some push, and the tracking errors average over all planned pushes), and edge
success needs a corner 0.025 m beyond the edge (`goal_overhang`; the paper says 0.03).

Closed loop (`closed_loop_policy`, `components.planning.evaluation`): ours is the paper's text
(`every_push`): after every push that leaves the object valid and outside the goal, replan from
the measured pose within `replan_time` (1 s); more than `max_pushes` pushes, a collision or
falling off the table is irrecoverable. The authors' script (`authors_once`): the whole first
plan runs; a plan that ended valid and short of the goal is replanned once from its final pose
(3 s, re-solved until exact, the obstacles at their true radius: `replan_obstacle_margin` 0)
and that plan runs.
"""

from __future__ import annotations

from typing import Any, Literal, get_args

ProtocolName = Literal["simulation", "authors"]
PROTOCOLS: tuple[ProtocolName, ...] = get_args(ProtocolName)
PAPER_HORIZON = 10  # the paper's closed-loop horizon of 10 pushes
AUTHORS_EDGE_OVERHANG = 0.025  # m beyond the edge for edge success in the authors' `is_edge_success`

# the fields a protocol sets, with their values; `simulation` holds PlannerConfig's defaults
PRESETS: dict[str, dict[str, Any]] = {
    "simulation": {"controls": "random", "execution": "simulate", "validity": "swept", "plan_failures": "bounded",
                   "target_yaw": "nearer", "redraw_starts_in_goal": True, "horizon": PAPER_HORIZON,
                   "open_loop_pushes": None, "repetition_seeds": "independent", "rescore": "none",
                   "closed_loop_policy": "every_push", "replan_time": 1.0, "replan_obstacle_margin": None,
                   "stop_at_goal": True, "goal_overhang": None},
    "authors": {"controls": "pool", "execution": "lookup", "validity": "end_state", "plan_failures": "resolve",
                "target_yaw": "authors", "redraw_starts_in_goal": False, "horizon": None,
                "open_loop_pushes": None, "repetition_seeds": "authors", "rescore": "simulate",
                "closed_loop_policy": "authors_once", "replan_time": 3.0, "replan_obstacle_margin": 0.0,
                "stop_at_goal": False, "goal_overhang": AUTHORS_EDGE_OVERHANG},
}
PROTOCOL_FIELDS: tuple[str, ...] = tuple(PRESETS["simulation"])


def protocol_settings(name: str) -> dict[str, Any]:
    """The planner fields protocol `name` sets (a ValueError naming the known ones otherwise)."""
    if name not in PRESETS:
        raise ValueError(f"unknown planning protocol {name!r}; known: {', '.join(PROTOCOLS)}")
    return {"protocol": name, **PRESETS[name]}
