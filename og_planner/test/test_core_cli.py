"""og-plan console script (og_planner.plan_cli:main): output, JSON, exit codes."""

import json

import pytest

from og_planner.plan_cli import main


def test_default_scenario_table(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "problem: paper_range_squared" in out
    assert "== initial path" in out and "== tlqg" in out
    assert "sum tr P+" in out and "tr P+_t (t=0..K)" in out
    for m in ("det_inv", "trace_inv", "neg_trace", "inv_lambda_min", "inv_lambda_max",
              "condition_number"):
        assert m + "=" in out
    assert "status converged" in out and "iterations" in out and "solve time" in out


def test_json_objectives_and_measures(capsys):
    assert main(["paper_range", "--objective", "tlqg", "og", "--measure", "condition_number",
                 "det_inv", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    labels = [r["label"] for r in doc["results"]]
    assert labels == ["initial path", "tlqg", "og (condition_number)", "og (det_inv)"]
    init, tlqg = doc["results"][0], doc["results"][1]
    assert init["status"] == "evaluated" and tlqg["status"] == "converged"
    assert tlqg["sum_trace"] <= init["sum_trace"]
    assert len(tlqg["trace_per_step"]) == 8


def test_problem_file(tmp_path, capsys):
    from og_planner.core.models.scenarios import load_scenario

    f = tmp_path / "p.json"
    f.write_text(json.dumps(load_scenario("paper_range_low_noise").to_dict()))
    assert main([str(f), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["problem"] == "paper_range_low_noise"


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["nope"], "scenario = 'nope'"),
        (["--objective", "xx"], "objective = 'xx'"),
        (["--objective", "og", "--measure", "yy"], "measure = 'yy'"),
        (["--max-iterations", "abc"], "--max-iterations"),
        (["--max-iterations", "0"], "max_iterations = 0"),
    ],
)
def test_bad_input_one_line_error(argv, needle, capsys):
    code = main(argv) if "abc" not in argv else None
    if code is None:
        with pytest.raises(SystemExit) as info:
            main(argv)
        code = info.value.code
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_bad_problem_file(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text("horizon: 0\n")
    assert main([str(f)]) == 2
    assert capsys.readouterr().err.startswith("og-plan: error: ")


def test_list(capsys):
    assert main(["--list"]) == 0
    assert capsys.readouterr().out.split() == ["paper_range_squared", "paper_range",
                                               "paper_range_low_noise", "diff_drive_range",
                                               "diff_drive_range_bearing"]


def test_lin_aware_objective(capsys):
    # one row per lin_aware solve (no measure loop), with its own promise next to the nominal
    assert main(["paper_range_squared", "--objective", "tlqg", "lin_aware", "--measure",
                 "condition_number", "det_inv", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    labels = [r["label"] for r in doc["results"]]
    assert labels[1:] == ["tlqg", "lin_aware"]
    la = doc["results"][2]
    assert la["status"] == "converged" and la["filter"] == "slr"
    assert la["construction"] == "slr" and la["quadrature"] == "gh"
    assert la["planned_sum_trace"] > la["sum_trace"] > 0
    assert "planned_sum_trace" not in doc["results"][1]
    assert main(["paper_range_squared", "--objective", "lin_aware"]) == 0
    assert "planned sum tr P+ (lin_aware, slr/gh)" in capsys.readouterr().out
