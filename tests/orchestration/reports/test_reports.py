"""Reports are computed from what the MLflow store holds: a sweep recorded with known curves
gives the learning curves, the data-efficiency share, planning tables and path-length change
that those curves imply, and the files are logged to the sweep's parent run."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from components.config import ConfigError
from orchestration.reports import analysis, paired, runs
from orchestration.reports import report as reports
from orchestration.store import tracking as tr
from tests.orchestration.reports import synthetic

NS = [10, 20, 30, 40]
# per method: error per n, one row per seed
CURVES = {
    ("mlp", "random"): [[0.10, 0.08, 0.06, 0.05], [0.12, 0.10, 0.07, 0.05]],
    ("residual", "bait"): [[0.07, 0.05, 0.04, 0.03], [0.07, 0.05, 0.04, 0.03]],
}
PLAN_VALUES = {"invalid_rate": 0.1, "solved_rate": 0.9, "plan_failure_rate": 0.1, "execution_failure_rate": 0.2,
               "tracking_error_state": 0.03, "tracking_error_push": 0.02, "planning_time": 0.3, "plan_attempts": 1.0,
               "pushes": 3.0, "replans": 0.0, "failed_short_of_goal_rate": 0.15}


def _plan_cell(t, exp, parent, key, params, success, length, **metrics):
    r = t.start_cell(exp, parent, key, "plan", "h", params)
    vals = {**PLAN_VALUES, "success_rate": success, "path_length": length, **metrics}
    t.log(r, [(m, v, params["data_size"]) for m, v in vals.items()])
    t.finish(r)


def _record_sweep(t: tr.Tracker) -> str:
    exp = t.experiment("rep")
    parent = t.parent_run(exp, "rep", {})
    for (model, strategy), seeds in CURVES.items():
        for seed, errs in enumerate(seeds):
            key = f"learn/mug/{model}-{strategy}/seed{seed}"
            r = t.start_cell(exp, parent, key, "learn", "h",
                             {"object": "mug", "model": model, "strategy": strategy, "seed": seed})
            t.log(r, [(m, e * s, n) for n, e in zip(NS, errs)
                      for m, s in (("test_se2", 1.0), ("test_position", 0.8), ("test_rotation", 1.0))])
            t.finish(r)
    b = t.start_cell(exp, parent, "baseline/mug", "baseline", "h", {"object": "mug", "model": "physics"})
    t.log(b, [("test_se2", 0.09, 0), ("test_position", 0.07, 0), ("test_rotation", 0.1, 0)])
    t.finish(b)
    for sampler, length, succ in (("uniform", 0.50, 0.4), ("active", 0.55, 0.6)):
        for rep in range(2):
            _plan_cell(t, exp, parent, f"plan/push_to_region/{sampler}/residual-bait/n20/rep{rep}",
                       {"task": "push_to_region", "sampler": sampler, "model": "residual", "strategy": "bait",
                        "data_size": 20, "repetition": rep, "closed_loop": False, "plan_failures": "bounded"},
                       succ + 0.1 * rep, length)
    f = t.start_cell(exp, parent, "learn/mug/mlp-bait/seed0", "learn", "h", {"object": "mug"})
    t.finish(f, "FAILED", error="RuntimeError: simulated failure")
    return parent


def test_budget_to_reach_interpolates() -> None:
    assert analysis.budget_to_reach(np.array([10, 20, 30]), np.array([0.1, 0.06, 0.04]), 0.08) == pytest.approx(15.0)
    assert analysis.budget_to_reach(np.array([10, 20]), np.array([0.05, 0.04]), 0.06) == 10.0
    assert math.isnan(analysis.budget_to_reach(np.array([10, 20]), np.array([0.1, 0.09]), 0.05))


def test_report_from_recorded_sweep(tracker: tr.Tracker, tmp_path: Path) -> None:
    parent = _record_sweep(tracker)
    out = tmp_path / "report"
    files = reports.write_report(tracker, "rep", out)
    names = {p.name for p in files}
    assert {"learning_curve_mug.png", "data_efficiency.png", "planning_success.png", "REPORT.md"} <= names
    assert "planning_problems.csv" not in names  # recorded without per-problem records: nothing to pair
    for p in files:
        assert p.stat().st_size > 0

    curves = pd.read_csv(out / "learning_curves.csv")
    mr = curves[(curves.method == "mlp-random") & (curves.n_labelled == 10)].iloc[0]
    assert mr["mean"] == pytest.approx(0.11) and mr["std"] == pytest.approx(np.std([0.10, 0.12], ddof=1))
    # MLP-random ends at 0.05 after 40 pushes; residual-BAIT reaches 0.05 at 20 pushes → 50 %
    eff = pd.read_csv(out / "data_efficiency.csv").iloc[0]
    assert eff["pushes_needed"] == pytest.approx(20.0) and eff["share"] == pytest.approx(0.5) and eff["reached"]
    plan = pd.read_csv(out / "planning.csv")
    act = plan[plan.sampler == "active"].iloc[0]
    assert act["success_rate"] == pytest.approx(0.65) and act["reps"] == 2
    assert act["loop"] == "open" and act["protocol"] == "simulation"  # recorded before protocols: ours, bounded
    assert act["plan_failure_rate"] == pytest.approx(0.1) and act["execution_failure_rate"] == pytest.approx(0.2)
    assert act["tracking_error_push"] == pytest.approx(0.02) and act["tracking_error_state"] == pytest.approx(0.03)
    plan_runs = pd.read_csv(out / "planning_runs.csv")
    assert (plan_runs["failed_short_of_goal_rate"] == 0.15).all() and "failed_push_budget_rate" in plan_runs.columns
    plc = pd.read_csv(out / "path_length_change.csv").set_index("length").loc["se2"]
    assert plc["change_pct"] == pytest.approx(10.0)

    md = (out / "REPORT.md").read_text()
    assert "learn/mug/mlp-bait/seed0" in md and "simulated failure" in md  # failed cells listed
    assert "0.0900" in md  # the physics baseline's error
    assert "![learning_curve_mug](learning_curve_mug.png)" in md
    logged = {f.path for f in tracker.client.list_artifacts(parent, "report")}
    assert "report/REPORT.md" in logged and "report/learning_curve_mug.png" in logged


def test_report_for_unknown_sweep_names_the_known_ones(tracker: tr.Tracker) -> None:
    _record_sweep(tracker)
    with pytest.raises(ConfigError, match="no sweep 'nope'.*rep"):
        runs.collect(tracker, "nope")


# --- data efficiency and the reproduction table on a synthetic store (issue 9) -------------------

N10 = list(range(10, 101, 10))
MLP_RANDOM = [0.20, 0.17, 0.15, 0.13, 0.11, 0.09, 0.08, 0.07, 0.06, 0.05]  # final error 0.05 at 100 pushes
CROSSES_AT_60 = [0.12, 0.10, 0.09, 0.07, 0.06, 0.048, 0.045, 0.04, 0.035, 0.03]  # first ≤ 0.05 at 60 (58.3 interpolated)
NEVER = [0.15, 0.13, 0.12, 0.11, 0.10, 0.09, 0.08, 0.07, 0.065, 0.06]  # never reaches 0.05


def _record_paper_like(t: tr.Tracker) -> None:
    exp = t.experiment("paperlike")
    parent = t.parent_run(exp, "paperlike", {})
    curves = {("mlp", "random"): MLP_RANDOM, ("mlp", "bait"): [e * 0.9 for e in MLP_RANDOM],
              ("residual", "random"): [e * 0.8 for e in MLP_RANDOM]}
    for obj, res_bait in (("mug", CROSSES_AT_60), ("banana", NEVER)):
        for (model, strategy), errs in {**curves, ("residual", "bait"): res_bait}.items():
            for seed in (0, 1):
                r = t.start_cell(exp, parent, f"learn/{obj}/{model}-{strategy}/seed{seed}", "learn", "h",
                                 {"object": obj, "model": model, "strategy": strategy, "seed": seed})
                t.log(r, [(m, e, n) for n, e in zip(N10, errs) for m in ("test_se2", "test_position", "test_rotation")])
                t.finish(r)
    # ours (simulation): active better, SE(2) paths +11 %, pushes +25 %; the authors': active worse in
    # success, SE(2) paths +2 %, pushes +10 %, closed-loop region 90 %
    protocols = {"simulation": ({"uniform": (1.0, 4.0, 0.5), "active": (1.11, 5.0, 0.7)}, 1.0),
                 "authors": ({"uniform": (1.0, 10.0, 0.6), "active": (1.02, 11.0, 0.5)}, 0.9)}
    for protocol, (cells, closed_success) in protocols.items():
        tag, failures = ("", "bounded") if protocol == "simulation" else ("/authors", "resolve")
        for task in ("push_to_region", "push_to_edge"):
            for sampler, push_err in (("uniform", 0.030), ("active", 0.020)):
                length, pushes, succ = cells[sampler]
                for rep in range(3):
                    _plan_cell(t, exp, parent, f"plan/{task}/{sampler}/residual-bait/n100{tag}/rep{rep}",
                               {"task": task, "sampler": sampler, "model": "residual", "strategy": "bait",
                                "data_size": 100, "repetition": rep, "closed_loop": False, "plan_failures": failures,
                                "protocol": protocol},
                               succ, length, tracking_error_push=push_err, tracking_error_state=0.05,
                               planned_pushes=pushes)
            for rep in range(3):
                _plan_cell(t, exp, parent, f"plan/{task}/active/residual-bait/n100/closed{tag}/rep{rep}",
                           {"task": task, "sampler": "active", "model": "residual", "strategy": "bait",
                            "data_size": 100, "repetition": rep, "closed_loop": True, "plan_failures": failures,
                            "protocol": protocol},
                           closed_success if task == "push_to_region" else 0.8, 1.2)


def test_first_size_reaching_reads_the_curve_at_measured_sizes() -> None:
    ns = np.array(N10)
    assert analysis.first_size_reaching(ns, np.array(CROSSES_AT_60), 0.05) == 60.0
    assert math.isnan(analysis.first_size_reaching(ns, np.array(NEVER), 0.05))
    assert analysis.budget_to_reach(ns, np.array(CROSSES_AT_60), 0.05) == pytest.approx(50 + 10 * 0.01 / 0.012)


def test_data_efficiency_and_reproduction_table_from_a_synthetic_store(tracker: tr.Tracker, tmp_path: Path) -> None:
    _record_paper_like(tracker)
    out = tmp_path / "report"
    reports.write_report(tracker, "paperlike", out)
    eff = pd.read_csv(out / "data_efficiency.csv").set_index("object")
    assert eff.loc["mug", "share"] == pytest.approx(0.6) and eff.loc["mug", "reached"]
    assert eff.loc["mug", "share_interpolated"] == pytest.approx((50 + 10 * 0.01 / 0.012) / 100)
    assert not eff.loc["banana", "reached"] and math.isnan(eff.loc["banana", "share"])  # not dropped: listed
    md = (out / "REPORT.md").read_text()
    assert "> 100 % (not reached)" in md and "60 %" in md
    assert "**≥ 80 %** over 2 objects (1 not reached" in md  # (60 % + 100 %) / 2, a lower bound

    claims = pd.read_csv(out / "reproduction.csv").set_index("claim")
    ours, authors = claims["verdict_simulation"].to_dict(), claims["verdict_authors"].to_dict()
    for learning_claim, want in (("residual < MLP at low data (test SE(2) error, fewest labels)", "holds"),
                                 ("BAIT < random (test SE(2) error over the rounds)", "does not hold"),  # banana's
                                 ("residual-BAIT reaches MLP-random's final error with ~55 % of the data",
                                  "does not hold")):
        assert ours[learning_claim] == authors[learning_claim] == want  # one learning, both columns
    success = "active ≥ regular planning in success"
    assert ours[success] == "holds" and authors[success] == "does not hold"
    assert ours["active ≥ regular in tracking error (authors' per-push ΔT error)"] == "holds"
    se2_len = "active paths +9–13 % longer (SE(2) length, planner metric)"
    push_len = "active paths +9–13 % longer (number of planned pushes)"
    assert ours[se2_len] == "holds" and ours[push_len] == "does not hold"  # +11 % / +25 %
    assert authors[se2_len] == "does not hold" and authors[push_len] == "holds"  # +2 % / +10 %
    closed = "closed-loop push-to-region reaches 100 % success"
    assert ours[closed] == "holds" and authors[closed] == "does not hold"
    row = claims.loc[success]
    assert row["n_simulation"] == 6 and "0.200 ± 0.000" in row["ours_simulation"]  # 2 tasks × 3 repetitions, +0.2
    assert "-0.100 ± 0.000" in row["ours_authors"]
    assert ("| part | claim | paper | criterion | ours_authors | n_authors | verdict_authors | ci_authors | ci_n_authors | "
            "n_for_2pts_authors | ci_verdict_authors | ours_simulation | n_simulation | verdict_simulation | "
            "ci_simulation |") in md
    # recorded without per-problem records: the interval columns say so, the HACMan rows lack curves
    assert (claims.loc[success, ["ci_authors", "ci_verdict_simulation"]] == "no per-problem pairing").all()
    assert claims.loc["edge: HACMan stays below ActivePusher", "ci_verdict_authors"] == "no HACMan curves"
    assert "no per-problem pairing" in md and "planning_success.png" in md
    plc = pd.read_csv(out / "path_length_change.csv")
    assert set(plc["length"]) == {"se2", "pushes"} and set(plc["protocol"]) == {"simulation", "authors"}


def test_the_readme_table_is_replaced_between_its_markers_and_nowhere_else(tracker: tr.Tracker, tmp_path: Path) -> None:
    _record_sweep(tracker)
    out = tmp_path / "rep"
    reports.write_report(tracker, "rep", out)
    start, end = reports.README_TABLE_START.format(sweep="rep", rows="it"), reports.README_TABLE_END
    readme = f"# intro\n\n{start}\n| old | table |\n{end}\n\n## after\n"
    new = reports.with_reproduction_table(readme, "rep", out)
    assert new.startswith(f"# intro\n\n{start}\n| part | claim |") and new.endswith(f"{end}\n\n## after\n")
    assert "| old | table |" not in new and new.count(start) == new.count(end) == 1
    table = new.split(start)[1].split(end)[0]
    assert table.strip() in (out / "REPORT.md").read_text()  # the report's own table, as REPORT.md shows it
    assert reports.with_reproduction_table(new, "rep", out) == new  # regenerating changes nothing
    with pytest.raises(ValueError, match="activepusher report other --readme"):
        reports.with_reproduction_table(readme, "other", out)
    with pytest.raises(ValueError, match="end of the reproduction table"):
        reports.with_reproduction_table(f"{start}\n| old |\n", "rep", out)


def test_the_readme_takes_its_learning_rows_from_one_sweep_and_its_planning_rows_from_another(
        tracker: tr.Tracker, tmp_path: Path) -> None:
    _record_paper_like(tracker)  # learning and a little planning
    _record_sweep(tracker)  # planning that differs: active ≥ uniform holds in "rep" only
    reports.write_report(tracker, "paperlike", tmp_path / "learning")
    reports.write_report(tracker, "rep", tmp_path / "planning")
    learning = reports.README_TABLE_START.format(sweep="paperlike", rows="its learning claims")
    planning = reports.README_TABLE_START.format(sweep="rep", rows="its planning claims")
    end = reports.README_TABLE_END
    readme = f"# intro\n{learning}\nold\n{end}\n\ntext\n{planning}\nold\n{end}\n## after\n"
    with pytest.raises(ValueError, match=re.escape("report other --readme` writes it|its learning claims|its planning claims")):
        reports.check_readme_markers(readme, "other")
    new = reports.with_reproduction_table(readme, "paperlike", tmp_path / "learning")
    assert new.split(planning)[1] == readme.split(planning)[1]  # the other sweep's block untouched
    new = reports.with_reproduction_table(new, "rep", tmp_path / "planning")
    first, second = new.split(learning)[1].split(end)[0], new.split(planning)[1].split(end)[0]
    assert "Rows from the sweep `paperlike`" in first and "Rows from the sweep `rep`" in second
    assert first.count("\n| ") == 4 and "| claim | paper | criterion | ours | n | verdict |" in first  # 3 learning rows
    assert "BAIT < random" in first and "active ≥ regular planning in success" not in first
    assert "BAIT < random" not in second and "edge: HACMan stays below ActivePusher" in second
    success = next(line for line in second.splitlines() if line.startswith("| active ≥ regular planning in success"))
    assert "| holds |" in success  # rep's records (paperlike's say "does not hold" under the authors' protocol)
    assert "verdict_simulation" in second and "verdict_authors" not in second  # rep planned one protocol
    assert "\\| CI:" in second  # a bar inside a cell is escaped, so the row keeps its columns
    assert reports.with_reproduction_table(new, "rep", tmp_path / "planning") == new  # regenerating changes nothing
    # a report written before the part (and interval) columns gives the same learning block
    (tmp_path / "old").mkdir()
    table = pd.read_csv(tmp_path / "learning" / "reproduction.csv", dtype=str, keep_default_na=False)
    table.drop(columns=[c for c in table if c == "part" or c.startswith(("ci", "n_for"))]).to_csv(
        tmp_path / "old" / "reproduction.csv", index=False)
    assert reports.with_reproduction_table(readme, "paperlike", tmp_path / "old") == \
        reports.with_reproduction_table(readme, "paperlike", tmp_path / "learning")


# --- per-problem records: the committed table, the paired verdicts, HACMan (issues 26, 27) -----

def _record_with_problems(t: tr.Tracker, tmp_path: Path, sweep: str = "paired", drop: tuple[str, ...] = ()
                          ) -> pd.DataFrame:
    """A sweep whose planning runs each log their problems.csv (the model column as the planner
    names it, the model kind; without the columns in `drop`); returns the table the runs hold."""
    table = synthetic.problems_table(seeds=1, problems=8)
    exp = t.experiment(sweep)
    parent = t.parent_run(exp, sweep, {})
    cell_keys = ["protocol", "task", "model", "sampler", "closed_loop", "model_seed", "data_size", "repetition"]
    for i, (key, rows) in enumerate(table.groupby(cell_keys)):
        protocol, task, method, sampler, closed, seed, size, rep = key
        model, strategy = method.split("-")
        params = {"task": task, "sampler": sampler, "model": model, "strategy": strategy, "data_size": size,
                  "repetition": rep, "closed_loop": bool(closed), "protocol": protocol}
        run = t.start_cell(exp, parent, f"plan/{i}", "plan", "h", params)
        t.log(run, [(m, v, size) for m, v in {**PLAN_VALUES, "success_rate": rows["success"].mean()}.items()])
        folder = tmp_path / sweep / str(i)
        folder.mkdir(parents=True)
        rows.drop(columns=["loop", *drop]).assign(model=model).to_csv(folder / "problems.csv", index=False)
        t.log_artifacts(run, folder)
        t.finish(run)
    return table


def test_report_commits_the_problems_and_redoes_every_verdict_from_them(tracker: tr.Tracker, tmp_path: Path) -> None:
    table = _record_with_problems(tracker, tmp_path)
    out = tmp_path / "report"
    out.mkdir()
    synthetic.hacman_curves().to_csv(out / "hacman_curves.csv", index=False)  # kept beside the report
    files = {p.name for p in reports.write_report(tracker, "paired", out)}
    assert {"planning_problems.csv", "paired_claims.csv", "closed_loop.png", "planning_success.png",
            "planning_path_length.png", "planning_tracking_error_push.png"} <= files

    problems = pd.read_csv(out / "planning_problems.csv")
    assert len(problems) == len(table) and set(problems["model"]) == {"mlp-random", "residual-bait"}  # named by run
    again = paired.planning_claims(problems)  # what a reader holding the committed table gets
    committed = pd.read_csv(out / "paired_claims.csv")
    pd.testing.assert_frame_equal(again.reset_index(drop=True), committed, check_dtype=False)

    claims = pd.read_csv(out / "reproduction.csv", keep_default_na=False).set_index("claim")
    pooled = again[again["scope"] == "all"].set_index(["protocol", "key"])
    for protocol in ("authors", "simulation"):
        success = claims.loc["active ≥ regular planning in success"]
        assert success[f"ci_verdict_{protocol}"] == pooled.loc[(protocol, "success"), "verdict"]
        assert int(success[f"ci_n_{protocol}"]) == pooled.loc[(protocol, "success"), "n"]
        assert "McNemar" in success[f"ci_{protocol}"]
        edge = claims.loc["edge: HACMan stays below ActivePusher"]
        assert edge[f"ci_verdict_{protocol}"] in (paired.SUPPORTED, paired.NOT_RESOLVED, paired.CONTRADICTED)
    md = (out / "REPORT.md").read_text()
    assert "## Paired statistics, per problem" in md and "Broken down" in md and "![closed-loop" in md
    assert "- **edge: HACMan stays below ActivePusher** (authors protocol): *" in md


def test_report_command_with_hacman_curves_fills_the_hacman_rows(tracker: tr.Tracker, tmp_path: Path) -> None:
    """`activepusher report --hacman-curves` (the CLI reads the file once and hands the curves on)."""
    from orchestration.cli.main import main

    _record_with_problems(tracker, tmp_path)
    curves = tmp_path / "curves.csv"
    synthetic.hacman_curves().to_csv(curves, index=False)
    out = tmp_path / "report"
    assert main(["report", "paired", "--tracking-uri", tracker.uri, "--out", str(out), "--no-log",
                 "--hacman-curves", str(curves)]) == 0
    claims = pd.read_csv(out / "reproduction.csv", keep_default_na=False).set_index("claim")
    region = claims.loc["region: HACMan reaches ActivePusher's success only with ≥ 10× more interactions"]
    assert region["ci_verdict_authors"] in (paired.SUPPORTED, paired.NOT_RESOLVED, paired.CONTRADICTED)
    assert "interactions ratio in (" in region["ci_authors"] and not (out / "hacman_curves.csv").exists()


def test_problems_recorded_before_pairing_give_figures_and_say_there_is_no_pairing(tracker: tr.Tracker,
                                                                                   tmp_path: Path) -> None:
    _record_with_problems(tracker, tmp_path, "older", drop=("model_seed", "closed_loop_policy", "start_in_goal",
                                                             "data_size", "repetition"))
    out = tmp_path / "report"
    files = {p.name for p in reports.write_report(tracker, "older", out)}
    assert {"planning_problems.csv", "planning_success.png", "closed_loop.png"} <= files
    problems = pd.read_csv(out / "planning_problems.csv")
    assert set(problems["data_size"]) == set(synthetic.SIZES)  # taken from the runs
    claims = pd.read_csv(out / "reproduction.csv", keep_default_na=False).set_index("claim")
    row = claims.loc["active ≥ regular planning in success"]
    assert row["ci_verdict_authors"] == row["ci_simulation"] == "no per-problem pairing"
    assert row["verdict_authors"] in ("holds", "does not hold")  # the mean-based verdict still stands
    assert "_no per-problem pairing_" in (out / "REPORT.md").read_text()


def test_bait_claim_without_rounds_after_the_initial_batch_says_no_data() -> None:
    """A sweep run with `learning.rounds=0` has only the initial batch, where both strategies hold the
    same pushes: the BAIT < random claim has nothing to compare and says so rather than failing."""
    from orchestration.reports.reproduction import NO_DATA, bait_below_random
    initial = pd.DataFrame([{"object": "mug", "model": m, "strategy": s, "seed": k, "n_labelled": 10, "test_se2": 0.1}
                            for m in ("mlp", "residual") for s in ("bait", "random") for k in (0, 1)])
    assert bait_below_random(initial)["verdict"] == NO_DATA
    later = initial.assign(n_labelled=20, test_se2=np.where(initial["strategy"] == "bait", 0.05, 0.08))
    assert bait_below_random(pd.concat([initial, later]))["verdict"] != NO_DATA
