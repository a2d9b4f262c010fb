import subprocess
import sys

from orchestration.cli.main import build_parser, main


def test_help_lists_every_command_with_help_text():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sub.choices, "no subcommands registered"
    helps = {a.dest: a.help for a in sub._choices_actions}
    for name in sub.choices:
        assert helps.get(name), f"command {name} has no help text"
    out = subprocess.run([sys.executable, "-m", "orchestration.cli.main", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for name in sub.choices:
        assert name in out.stdout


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
