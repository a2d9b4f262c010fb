"""The paper's RL baseline, HACMan (Zhou et al., CoRL 2023), on our planar push tasks.

- `env`: a task as a `gymnasium.Env` (the one simulator, task and closed-loop verdicts);
- `contacts`: the candidate contact points, each a (side, offset) of the push skill;
- `network`: the critic and actor maps over those points;
- `hacman`: the agent and HACMan's TD3 variant;
- `training`: rounds of parallel episodes, evaluations on the planning problems, checkpoints;
- `config`: the settings (`configs/rl/hacman.yaml`).

No Ray, no MLflow here: `orchestration.execution.rl_rollouts` runs the pushes on simulator
actors and `orchestration.sweep.rl_runner` records a training in MLflow.
"""
