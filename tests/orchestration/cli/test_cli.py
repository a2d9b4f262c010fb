import subprocess
import sys

from orchestration.cli.main import build_parser, main


def test_help_lists_every_command_with_help_text_and_says_how_to_reach_the_others():
    """The first screen of `activepusher --help` is the user's commands, each with its help line;
    a developer's command (bench) is left out of the list and named in the closing note instead,
    beside the exit statuses; it still runs."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sub.choices, "no subcommands registered"
    helps = {a.dest: a.help for a in sub._choices_actions}
    out = subprocess.run([sys.executable, "-m", "orchestration.cli.main", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    listed, _, note = out.stdout.partition("\noptions:")
    for name in sub.choices:
        if name == "bench":
            assert name not in helps and f"\n    {name} " not in listed
            assert "activepusher bench TARGET" in note and "activepusher bench --help" in note
        else:
            assert helps.get(name), f"command {name} has no help text"
            assert f"\n    {name}" in listed
    assert "143 SIGTERM" in note and "130 Ctrl-C" in note and "2 bad input" in note
    bench = subprocess.run([sys.executable, "-m", "orchestration.cli.main", "bench", "--help"], capture_output=True,
                           text=True)
    assert bench.returncode == 0 and "uncertainty" in bench.stdout and "figures" in bench.stdout


def test_predict_prints_the_analytical_effect(capsys):
    assert main(["predict", "--object", "cracker_box", "--push", "0,0,0.1"]) == 0
    out = capsys.readouterr().out
    assert "-0.1000" in out  # a centred side-0 push of 0.1 m moves the box 0.1 m towards −x


def test_bad_input_is_one_clear_line_and_exit_2(capsys):
    assert main(["predict", "--object", "cracker_box", "--push", "5,0,0.1"]) == 2
    err = capsys.readouterr().err
    assert "side must be one of" in err and "Traceback" not in err
    assert main(["predict", "--object", "teapot", "--push", "0,0,0.1"]) == 2
    assert "known objects" in capsys.readouterr().err


def test_config_show_applies_overrides(capsys):
    assert main(["config", "object", "mug", "--set", "mass=0.2"]) == 0
    assert "mass: 0.2" in capsys.readouterr().out


def test_config_show_resolves_tasks_and_sweeps(capsys):
    assert main(["config", "task", "push_to_edge", "--set", "planner.time_limit=1.5"]) == 0
    assert "time_limit: 1.5" in capsys.readouterr().out
    assert main(["config", "sweep", "smoke", "--set", "learning.seeds=[3]"]) == 0
    out = capsys.readouterr().out
    assert "seeds:\n  - 3" in out
    assert main(["config", "sweep", "smoke", "--set", "learning.seeds=[]"]) == 2
    assert "seeds" in capsys.readouterr().err


def test_config_sweep_says_what_the_planning_cells_run_per_protocol(capsys):
    """`config sweep`'s planning.planner is the planner's defaults under the fields the sweep sets;
    the cells run the protocol's preset: the notes under it say what, per protocol and task, as
    the cells' own configs have it, and the output stays a YAML of the sweep alone."""
    import yaml

    from orchestration.sweep.cells import expand
    from orchestration.sweep.config import load_sweep

    sets = ["planning.protocol=both"]
    assert main(["config", "sweep", "smoke", "--set", *sets]) == 0
    out = capsys.readouterr().out
    dumped = yaml.safe_load(out)
    assert dumped["planning"]["planner"]["controls"] == "random"  # the block itself: the defaults
    comments = [ln[2:] for ln in out.splitlines() if ln.startswith("# ")]
    start = next(i for i, ln in enumerate(comments) if ln in ("simulation:", "authors:"))  # after the words
    notes = yaml.safe_load("\n".join(comments[start:]))
    cells = {(c.config["protocol"], c.config["task"]): c for c in expand(load_sweep("smoke", sets)) if c.kind == "plan"}
    assert {p for p, _ in cells} == {"simulation", "authors"}
    for (protocol, task), cell in cells.items():
        shown = notes[protocol][task]
        if shown == "as planning.planner above":
            shown = {}
        ran = {**dumped["planning"]["planner"], **shown}
        assert {k: ran[k] for k in cell.config["task_config"]["planner"]} == cell.config["task_config"]["planner"]
    assert notes["authors"]["push_to_edge"]["controls"] == "pool"
    assert main(["config", "sweep", "smoke", "--set", "planning.enabled=false"]) == 0
    assert "# What the planning cells run" not in capsys.readouterr().out


def test_sweep_object_flag_runs_the_sweep_on_that_object(capsys, tmp_path):
    """`sweep --object NAME` is `--set objects=[NAME]`: the cells are that object's, none other's."""
    # its own data dir: a dataset of the repository's results/ collected with an older mug would be
    # refused (rightly), which is not what this test is about
    code = main(["sweep", "smoke", "--object", "mug", "--set", "planning.enabled=false", "--dry-run",
                 "--set", f"data.dir={tmp_path / 'datasets'}",
                 "--backend", "local", "--results-dir", str(tmp_path), "--tracking-uri",
                 f"sqlite:///{tmp_path}/mlflow.db"])
    assert code == 0
    cells = [line.split()[0] for line in capsys.readouterr().out.splitlines() if line.startswith("  ")]
    assert cells and all("/mug" in c for c in cells)
    assert "data/mug" in cells


def test_learn_help_describes_the_command_and_offers_every_label_source():
    """`learn --help` says what a run does; `--labels` offers what a sweep's learning.labels does."""
    import typing

    from orchestration.sweep.config import LearningGrid

    parser = build_parser()
    learn = next(a for a in parser._actions if a.dest == "command").choices["learn"]
    assert learn.description and "resumes" in learn.description
    labels = next(a for a in learn._actions if a.dest == "labels")
    assert set(labels.choices) == set(typing.get_args(LearningGrid.model_fields["labels"].annotation))
