"""Kinodynamic push planning with OMPL's SST (the only package that imports ompl).

OMPL itself is imported lazily by `components.planning.ompl_adapter` (which also applies the
1.7.0 wheel's loader workaround first), so loading task configs needs no OMPL.
"""

from components.planning.tasks import Task, TaskConfig, known_tasks, load_task

__all__ = ["Task", "TaskConfig", "known_tasks", "load_task"]
