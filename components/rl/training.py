"""Training HACMan: parallel episodes, off-policy updates, evaluations on the planning problems,
and checkpoints that a SIGKILL cannot corrupt.

A round steps every training episode once: the agent chooses the pushes (uniformly at random
before `learning_starts` interactions), they are handed to an executor (in-process MuJoCo, or
simulator actors on Ray, `orchestration.execution.rl_rollouts`), and while they run the learner
makes the round's gradient updates (`updates_per_interaction` per interaction, on what the
replay buffer held before the round). Then the outcomes enter the buffer and finished episodes
restart. So the order of every random draw and every update is fixed by the seed, whatever the
executor and however long its pushes take: a run is reproducible, and a resumed run is the
run that was never interrupted.

Checkpoints (`checkpoint.pt` in the run's folder, written whole to a temporary file then renamed
over the old one) hold everything the next round depends on: the networks, their optimizers,
the replay buffer, the interaction and update counts, every random state (the agent's, the
episodes', torch's and numpy's global one, which Stable-Baselines3's buffer samples with), the
episodes in progress and the curve. A run killed at any moment resumes from the last
checkpoint and redoes exactly the rounds after it: no interaction is lost or recorded twice.

Evaluations (every `eval_every` interactions, and once before training) run the greedy policy
closed loop from each of the task's planning problems (`Task.problems(eval_problems,
problem_seed)`, the starts ActivePusher's closed loop plans from) among the task's fixed
obstacles, at most `max_pushes` pushes, with the planners' verdicts (`components.rl.env`).
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer

from components.errors import UserError
from components.outcomes import PushResult
from components.planning.tasks import Task
from components.rl.config import HACManConfig
from components.rl.env import LayoutWorlds, PushRequest, PushTaskEnv
from components.rl.hacman import HACMan
from components.rl.network import distance_of
from components.threads import torch_threads

CHECKPOINT = "checkpoint.pt"
FORMAT = 1


class CheckpointMismatchError(UserError):
    """The checkpoint folder holds a run of another task, seed or configuration."""


class PushExecutor(Protocol):
    """Runs pushes somewhere; `submit` returns at once, `gather` waits for the outcomes in order."""

    def submit(self, requests: Sequence[PushRequest]) -> Any: ...

    def gather(self, handle: Any) -> list[PushResult]: ...


class LocalExecutor:
    """In this process, one push after another (the pushes run in `gather`)."""

    def __init__(self, task: Task, sim_config: Any = None) -> None:
        self.worlds = LayoutWorlds(task, sim_config)

    def submit(self, requests: Sequence[PushRequest]) -> list[PushRequest]:
        return list(requests)

    def gather(self, handle: list[PushRequest]) -> list[PushResult]:
        return [self.worlds.push(r) for r in handle]


@dataclass
class CurvePoint:
    """One evaluation: closed-loop success on the planning problems after `interactions`."""

    interactions: int
    success: float
    n_problems: int
    successes: int
    mean_pushes: float  # pushes used by the successful problems (NaN if none)
    updates: int
    failures: dict[str, int] = field(default_factory=dict)


def evaluate(agent: HACMan, task: Task, problems: np.ndarray, executor: PushExecutor, cfg: HACManConfig,
             rng: np.random.Generator | None = None) -> tuple[list[bool], list[str], list[int]]:
    """The greedy policy from every problem at once: per problem success, failure and pushes used."""
    envs = [PushTaskEnv(task, problems, cfg.scene, cfg.max_pushes, cfg.points_per_side) for _ in problems]
    obs = [env.reset(options={"problem": i})[0] for i, env in enumerate(envs)]
    success = [bool(task.in_goal(p)) for p in problems]  # none with the redrawn starts; kept ones succeed at 0
    failure = ["" for _ in problems]
    pushes = [0 for _ in problems]
    active = [i for i, ok in enumerate(success) if not ok]
    while active:
        actions = agent.act(np.stack([obs[i] for i in active]), rng or np.random.default_rng(0), explore=False)
        us = agent.grid.pushes(actions[:, 0].astype(np.int64), np.asarray(distance_of(actions[:, 1])))
        outs = executor.gather(executor.submit([envs[i].request(u) for i, u in zip(active, us)]))
        still = []
        for i, out in zip(active, outs):
            obs[i], _, term, trunc, info = envs[i].advance(out)
            pushes[i] = info["pushes"]
            if term or trunc:
                success[i], failure[i] = info["success"], info["failure"]
            else:
                still.append(i)
        active = still
    return success, failure, pushes


def identity(task: Task | str, seed: int, cfg: HACManConfig) -> dict[str, Any]:
    """What a checkpoint must match to be resumed: the task, the seed and every setting."""
    return {"task": task.name if isinstance(task, Task) else str(task), "seed": int(seed),
            "config": cfg.model_dump(mode="json")}


def check_checkpoint(folder: str | Path, task: Task | str, seed: int, cfg: HACManConfig) -> None:
    """CheckpointMismatchError if `folder` holds a checkpoint of another run (before any work)."""
    path = Path(folder) / CHECKPOINT
    if path.is_file():
        _check_identity(path, torch.load(path, weights_only=False), identity(task, seed, cfg))


def _check_identity(path: Path, state: dict[str, Any], want: dict[str, Any]) -> None:
    found = {k: state.get(k) for k in want}
    if state.get("format") != FORMAT or found != want:
        what = [k for k in want if found[k] != want[k]] or ["format"]
        raise CheckpointMismatchError(f"{path} holds a run with another {', '.join(what)}; "
                                      "use another folder, or the same settings to resume it")


class Trainer:
    """One HACMan training run on one task (see the module docstring); `run` trains up to a
    number of interactions, resuming from `folder`'s checkpoint when there is one."""

    def __init__(self, task: Task, cfg: HACManConfig, seed: int, executor: PushExecutor,
                 folder: str | Path | None = None, sim_config: Any = None) -> None:
        self.task, self.cfg, self.seed, self.executor = task, cfg, int(seed), executor
        self.folder = Path(folder) if folder is not None else None
        self.identity = identity(task, self.seed, cfg)
        self.problems = task.problems(cfg.eval_problems, cfg.problem_seed)
        self.envs = [PushTaskEnv(task, None, cfg.scene, cfg.max_pushes, cfg.points_per_side) for _ in range(cfg.envs)]
        self.grid = self.envs[0].grid
        self.agent = HACMan(self.grid, task.table_half, cfg, seed)
        self.buffer = ReplayBuffer(cfg.buffer_size, self.envs[0].observation_space,
                                   gym.spaces.Box(np.array([0.0, -1.0]), np.array([self.grid.n_points - 1.0, 1.0]),
                                                  dtype=np.float64),
                                   device="cpu", n_envs=cfg.envs, handle_timeout_termination=True)
        self.rng = np.random.default_rng([self.seed, 1])
        np.random.seed(int(np.random.SeedSequence([self.seed, 2]).generate_state(1)[0]))  # the buffer's sampler
        torch.manual_seed(self.seed)
        self.obs = np.stack([env.reset(seed=int(np.random.SeedSequence([self.seed, 3, k]).generate_state(1)[0]))[0]
                             for k, env in enumerate(self.envs)])
        self.interactions = 0
        self.update_credit = 0.0
        self.curve: list[CurvePoint] = []
        self.episodes: Counter[str] = Counter()  # training episodes by how they ended ('' = success)
        self.resumed = self._load()

    # ---- the loop ----------------------------------------------------------------------------
    def run(self, interactions: int, on_eval: Callable[[CurvePoint], None] | None = None,
            on_checkpoint: Callable[[Trainer], None] | None = None) -> list[CurvePoint]:
        with torch_threads(1):  # small networks: intra-op threads only cost on a shared CPU
            return self._run(interactions, on_eval, on_checkpoint)

    def _run(self, interactions: int, on_eval: Callable[[CurvePoint], None] | None,
             on_checkpoint: Callable[[Trainer], None] | None) -> list[CurvePoint]:
        cfg = self.cfg
        if not self.curve:
            self._evaluate(on_eval)
            self._save(on_checkpoint)
        while self.interactions < interactions:
            self._round()
            if self.interactions % cfg.eval_every == 0 or self.interactions >= interactions:
                if self.curve[-1].interactions != self.interactions:
                    self._evaluate(on_eval)
            if self.interactions % cfg.checkpoint_every == 0 or self.curve[-1].interactions == self.interactions:
                self._save(on_checkpoint)
        return self.curve

    def _round(self) -> None:
        cfg, n = self.cfg, len(self.envs)
        learning = self.interactions >= cfg.learning_starts
        actions = self.agent.act(self.obs, self.rng, explore=True) if learning else self.agent.random_act(n, self.rng)
        us = self.grid.pushes(actions[:, 0].astype(np.int64), np.asarray(distance_of(actions[:, 1])))
        handle = self.executor.submit([env.request(u) for env, u in zip(self.envs, us)])
        if learning and self.buffer.size() > 0:
            self.update_credit += n * cfg.updates_per_interaction
            while self.update_credit >= 1.0:
                self.agent.update(self.buffer.sample(cfg.batch_size))
                self.update_credit -= 1.0
        outs = self.executor.gather(handle)
        steps = [env.advance(out) for env, out in zip(self.envs, outs)]
        next_obs = np.stack([s[0] for s in steps])
        rewards = np.array([s[1] for s in steps])
        dones = np.array([s[2] or s[3] for s in steps])
        infos = [{"TimeLimit.truncated": bool(s[3] and not s[2])} for s in steps]
        self.buffer.add(self.obs, next_obs, actions, rewards, dones, infos)
        for k, (env, s) in enumerate(zip(self.envs, steps)):
            if s[2] or s[3]:
                self.episodes[s[4]["failure"]] += 1
                next_obs[k] = env.reset()[0]
        self.obs = next_obs
        self.interactions += n

    def _evaluate(self, on_eval: Callable[[CurvePoint], None] | None) -> None:
        success, failure, pushes = evaluate(self.agent, self.task, self.problems, self.executor, self.cfg)
        used = [p for p, ok in zip(pushes, success) if ok]
        point = CurvePoint(self.interactions, float(np.mean(success)), len(success), int(sum(success)),
                           float(np.mean(used)) if used else float("nan"), self.agent.updates,
                           dict(Counter(f for f in failure if f)))
        self.curve.append(point)
        if on_eval is not None:
            on_eval(point)

    # ---- checkpoints -------------------------------------------------------------------------
    @property
    def checkpoint_path(self) -> Path | None:
        return self.folder / CHECKPOINT if self.folder is not None else None

    def _save(self, on_checkpoint: Callable[[Trainer], None] | None) -> None:
        path = self.checkpoint_path
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {"format": FORMAT, **self.identity, "interactions": self.interactions,
                 "update_credit": self.update_credit, "agent": self.agent.state_dict(), "buffer": self.buffer,
                 "rng": self.rng.bit_generator.state, "numpy_global": np.random.get_state(),
                 "torch_rng": torch.get_rng_state(), "envs": [env.episode_state() for env in self.envs],
                 "obs": self.obs, "curve": [asdict(p) for p in self.curve], "episodes": dict(self.episodes)}
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        torch.save(state, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        if on_checkpoint is not None:
            on_checkpoint(self)

    def _load(self) -> bool:
        path = self.checkpoint_path
        if path is None or not path.is_file():
            return False
        state = torch.load(path, weights_only=False)
        _check_identity(path, state, self.identity)
        self.interactions, self.update_credit = int(state["interactions"]), float(state["update_credit"])
        self.agent.load_state_dict(state["agent"])
        self.buffer = state["buffer"]
        self.rng.bit_generator.state = state["rng"]
        np.random.set_state(state["numpy_global"])
        torch.set_rng_state(state["torch_rng"])
        for env, s in zip(self.envs, state["envs"]):
            env.restore_episode(s)
        self.obs = state["obs"]
        self.curve = [CurvePoint(**p) for p in state["curve"]]
        self.episodes = Counter(state["episodes"])
        return True

    def networks(self) -> dict[str, Any]:
        """The trained maps alone (what a user loads to act): actor, critic and their config."""
        return {"actor": self.agent.actor.state_dict(), "critic": self.agent.critic.state_dict(),
                **self.identity, "interactions": self.interactions}
