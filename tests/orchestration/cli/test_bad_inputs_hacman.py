"""The bad-input table's rows for a sweep's `hacman` block (the RL baseline's cells): the real
command, in this process, exits 2 with one line on stderr naming the field at fault, prints no
traceback, and writes nothing, before any training or tracking store."""

from __future__ import annotations

import pytest
from test_bad_inputs import _refused, files, workdir  # noqa: F401 - the table's fixtures, used by name

SWEEP = ["sweep", "hacman", "--backend", "local", "--dry-run", "--results-dir", "{w}/res"]

# (id, --set overrides of the hacman sweep, words the line names)
ROWS = [
    ("interactions-0", ["hacman.interactions=0"], ["hacman.interactions = 0", "greater than 0"]),
    ("interactions-negative", ["hacman.interactions=-1"], ["hacman.interactions = -1", "greater than 0"]),
    ("interactions-1e12", ["hacman.interactions=1000000000000"],
     ["hacman.interactions = 1000000000000", "less than or equal to 10000000"]),
    ("interactions-1e12-text", ["hacman.interactions=1e12"], ["hacman.interactions", "1e12"]),
    ("interactions-fraction", ["hacman.interactions=2.5"], ["hacman.interactions = 2.5"]),
    ("interactions-not-a-multiple-of-envs", ["hacman.interactions=61"],
     ["hacman.interactions = 61", "multiple of envs = 2"]),
    ("seeds-empty", ["hacman.seeds=[]"], ["hacman.seeds", "empty"]),
    ("seeds-twice", ["hacman.seeds=[0,0]"], ["hacman.seeds", "twice"]),
    ("seed-negative", ["hacman.seeds=[-1]"], ["hacman.seeds.0 = -1"]),
    ("seed-1e20", ["hacman.seeds=[100000000000000000000]"], ["hacman.seeds.0", "4294967295"]),
    ("tasks-empty", ["hacman.tasks=[]"], ["hacman.tasks", "empty"]),
    ("task-unknown", ["hacman.tasks=[push_to_moon]"], ["hacman.tasks", "unknown task 'push_to_moon'", "push_to_edge"]),
    ("set-unknown-key", ["hacman.set.hiddn=[16]"], ["hacman.set", "hiddn: unknown key"]),
    ("set-bad-value", ["hacman.set.eval_every=0"], ["hacman.set", "eval_every = 0"]),
    ("set-eval-every-odd", ["hacman.set.eval_every=5"], ["hacman.set", "eval_every = 5", "multiple of envs"]),
    ("set-not-a-mapping", ["hacman.set=3"], ["hacman.set = 3", "dictionary"]),
    ("set-scene-not-a-section", ["hacman.set.scene=3"], ["hacman.set", "scene = 3"]),
    ("workers-0", ["hacman.workers=0"], ["hacman.workers = 0", "greater than 0"]),
    ("unknown-key", ["hacman.budget=5"], ["hacman.budget", "unknown key"]),
    ("no-objects-with-planning", ["planning.enabled=true"], ["objects must name at least one",
                                                            "planning.enabled: false"]),
]


@pytest.mark.parametrize("sets, words", [pytest.param(s, w, id=i) for i, s, w in ROWS])
def test_a_bad_hacman_block_is_one_line_exit_2_and_writes_nothing(files, workdir, capsys, sets,  # noqa: F811
                                                                  words) -> None:
    argv = [a.format(w=workdir) for a in SWEEP] + [x for s in sets for x in ("--set", s)]
    _refused(argv, words, (files, workdir), capsys)
