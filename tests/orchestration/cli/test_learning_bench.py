"""The learning benchmarks run at tiny sizes and their fast and baseline paths agree (no timing
is asserted: speed is what the benchmarks report, not what tests check)."""

import json
import math

import pytest

from components.config import REPO_ROOT
from orchestration.cli.main import main


def test_bench_uncertainty_fast_path_agrees_with_the_jacobian(capsys):
    assert main(["bench", "uncertainty", "--candidates", "200", "--train", "20", "--repeats", "2",
                 "--baseline-repeats", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["candidates"] == 200 and res["parameters"] == 9827
    assert res["max_rel_difference_vs_float64"] < 1e-5  # the fast float32 model against its float64 twin
    assert res["min_variance"] >= 0 and res["max_variance_at_training_points"] < res["median_variance"]
    # the limit: the method's FLOPs at a matmul rate measured in the same run; no run beats it by much
    assert res["gflop_per_call"] > 0 and res["matmul_gflops_float64"] > 0
    assert 0 < res["fraction_of_limit"] < 1.5
    # a roofline: every phase's FLOPs and bytes, each phase bound by the larger of its two times
    phases = res["limit_phases"]
    assert set(phases) == {"factors", "kernel", "whitening", "prior"} and res["memory_gbps"] > 0
    assert all(p["bound"] == ("compute" if p["compute_ms"] >= p["memory_ms"] else "memory") for p in phases.values())
    assert math.isclose(sum(max(p["compute_ms"], p["memory_ms"]) for p in phases.values()), res["limit_ms"], abs_tol=0.05)
    # the kernel's own product shapes, timed: a rate, and its ratio to the square-product rate the limit assumes
    assert res["kernel_shapes_gflops_float64"] > 0
    assert res["kernel_shapes_rate_fraction"] == pytest.approx(res["kernel_shapes_gflops_float64"] / res["matmul_gflops_float64"],
                                                               rel=0.02)


def test_the_roofline_takes_the_larger_time_per_phase():
    from orchestration.cli.benchmarks._limits import Phase, Rates, roofline

    roof = roofline([Phase("gemm", 2e9, 1e6), Phase("stream", 1e6, 4e9)], Rates(gflops=1.0, gbps=2.0, threads=1))
    assert roof["phases"]["gemm"]["bound"] == "compute" and roof["phases"]["stream"]["bound"] == "memory"
    assert math.isclose(roof["limit_s"], 2.0 + 2.0)


def test_the_learning_benches_size_the_network_for_the_object_config(capsys):
    assert main(["bench", "bait", "--object", "no_such_object", "--json"]) == 2
    assert "--object" in capsys.readouterr().err


def test_bench_uncertainty_refuses_a_device_it_does_not_have(capsys):
    assert main(["bench", "uncertainty", "--device", "nosuchdevice"]) == 2
    assert "--device" in capsys.readouterr().err


def test_bench_bait_beats_random_on_its_objective(capsys):
    assert main(["bench", "bait", "--pool", "150", "--train", "20", "--batch", "5", "--repeats", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["objective_bait_fb"] < res["objective_random_mean5"] < res["objective_before"]
    assert set(res["limit_phases"]) == {"factors", "whitening", "row_norms", "greedy"} and 0 < res["fraction_of_limit"]
    assert res["row_norm_tile_gflops_float32"] > 0 and res["row_norm_tile_rate_fraction"] > 0


def test_bench_train_all_three_loops_learn(capsys):
    assert main(["bench", "train", "--pushes", "40", "--epochs", "15", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    losses = [res["dataloader_final_loss"], res["autograd_final_loss"], res["fused_final_loss"]]
    # each loop learned: its final loss is far below the untrained model's (seen: 0.24 → ~0.02) ...
    assert 0 < max(losses) < 0.3 * res["untrained_loss"]
    # ... and they agree, being the same algorithm
    assert max(losses) < 2 * min(losses)
    lo, hi = res["fused_final_loss_range_over_seeds"]
    assert 0 < lo <= res["fused_final_loss"] <= hi
    # the seeds fitted together as one batched network end where each fitted alone does
    assert res["seeds"] == 5 and res["seeds_max_weight_difference"] == 0.0 and res["seeds_fused_s"] > 0


def test_measured_figures_rows_are_regenerated_from_the_benches_json(capsys, tmp_path):

    lines = []
    for args in (["uncertainty", "--candidates", "100", "--train", "10", "--repeats", "1", "--baseline-repeats", "1"],
                 ["bait", "--pool", "60", "--train", "10", "--batch", "3", "--repeats", "1"],
                 ["train", "--pushes", "20", "--epochs", "3", "--noise-seeds", "1"]):
        assert main(["bench", *args, "--json"]) == 0
        lines.append(capsys.readouterr().out.strip())
    (tmp_path / "b.jsonl").write_text("\n".join(lines) + "\n")
    readme = REPO_ROOT / "docs" / "measurements.md"  # the dated figures, beside README
    (tmp_path / "measurements.md").write_text(readme.read_text())
    assert main(["bench", "figures", "--from", str(tmp_path / "b.jsonl"), "--write", "--table",
                 str(tmp_path / "measurements.md")]) == 0
    new = (tmp_path / "measurements.md").read_text()
    mine = tuple(f"| `activepusher bench {b}` |" for b in ("uncertainty", "bait", "train"))
    old_lines, new_lines = readme.read_text().splitlines(), new.splitlines()
    assert len(old_lines) == len(new_lines)  # rows replaced in place, nothing added or lost
    for o, n in zip(old_lines, new_lines):
        if o.startswith(mine):
            assert n.startswith(o[: o.index("` |") + 3]) and n != o
        else:
            assert n == o  # every other line, other benches' rows included, untouched
    rows = {ln.split("|")[1].strip(): ln for ln in new_lines if ln.startswith(mine)}
    assert "100 candidates" in rows["`activepusher bench uncertainty`"]
    assert "from 60" in rows["`activepusher bench bait`"] and "on 20 pushes" in rows["`activepusher bench train`"]
    assert main(["bench", "figures", "--from", str(tmp_path / "missing.jsonl")]) == 2


def test_bench_plan_reports_both_samplers_and_their_ratios(capsys):
    assert main(["bench", "plan", "--problems", "2", "--time-limit", "1", "--anytime", "0.2", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["samplers"]) == {"uniform", "active"}
    u, a = res["samplers"]["uniform"], res["samplers"]["active"]
    # both samplers ran in the anytime phase, so the ratio is of two real rates (no value asserted: speed)
    assert u["anytime_props_per_s"] > 0 and a["anytime_props_per_s"] > 0
    assert 0 < res["props_ratio_anytime"] < math.inf and 0 < res["props_ratio_first"] < math.inf
    assert a["anytime_props_per_cpu_s"] > 0 and u["anytime_props_per_cpu_s"] > 0
    # the floor (the same searches replayed with callbacks that only return recorded values) ran
    assert res["floor_props_per_s"] > 0 and res["fraction_of_floor"] > 0 and res["fraction_of_floor_cpu"] > 0
    assert 0 <= a["solved"] <= 2 and 0 <= u["solved"] <= 2 and a["plan_variance"] > 0
    # the first-solution ratio on the problems both solved: at most as many as either solved, and a
    # real ratio exactly when there is one
    assert 0 <= res["both_solved"] <= min(a["solved"], u["solved"])
    assert (0 < res["first_solution_ratio_both_solved"] < math.inf) == (res["both_solved"] > 0)
    # what the ratio pays for: active sampling spends a larger share of planning in the model (the
    # variance of b candidates per control; seen 0.39 against 0.04) and its plans push where the
    # model is surer (seen 3.2e-5 against 5.1e-5): with the samplers swapped both fail
    assert 0 <= u["model_share_anytime"] < a["model_share_anytime"] < 1
    assert a["plan_variance"] < u["plan_variance"]


def test_on_one_thread_the_benches_also_give_cpu_and_paired_fractions(capsys):
    """On one thread the kernel and the rates are also timed in thread CPU seconds, and call by
    call against a GEMM rate measured just before each call."""
    import torch

    old = torch.get_num_threads()
    try:
        assert main(["bench", "uncertainty", "--candidates", "300", "--train", "20", "--repeats", "2",
                     "--baseline-repeats", "1", "--threads", "1", "--json"]) == 0
        unc = json.loads(capsys.readouterr().out)
        assert main(["bench", "bait", "--pool", "150", "--train", "20", "--batch", "5", "--repeats", "1",
                     "--threads", "1", "--json"]) == 0
        bait = json.loads(capsys.readouterr().out)
    finally:
        torch.set_num_threads(old)
    for res in (unc, bait):
        assert res["fraction_of_limit_cpu"] > 0 and res["fraction_of_limit_paired"] > 0
    assert unc["kernel_threads"] == 1 and unc["limit_cpu_ms"] > 0 and bait["limit_cpu_s"] > 0
