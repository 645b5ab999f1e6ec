"""The benchmark: its CSV, resuming after an interruption, its table and its plot."""

from __future__ import annotations

import csv

import pytest

from staxbt.bench import COLUMNS, main, read_rows, summarise, table_markdown

REQUIRED = ["policy", "n_objects", "scene_index", "scene_seed", "success", "steps",
            "mean_decision_s", "failure_reason"]


def _bench(out, *extra):
    return main(["--policies", "darss,oracle", "--objects", "6", "--workers", "1",
                 "--out", str(out), *extra])


def test_csv_schema_table_and_plot(tmp_path, capsys):
    assert _bench(tmp_path, "--trials", "3") == 0
    with (tmp_path / "trials.csv").open() as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames[:len(REQUIRED)] == REQUIRED
        rows = list(reader)
    assert len(rows) == 6
    assert {r["policy"] for r in rows} == {"darss", "oracle"}
    for r in rows:
        assert r["success"] in ("0", "1") and int(r["steps"]) >= 0
        assert float(r["mean_decision_s"]) >= 0 and int(r["scene_seed"]) >= 0
    table = (tmp_path / "table.md").read_text()
    assert "| darss | SR |" in table and "| oracle | SR |" in table and "6 objs" in table
    assert (tmp_path / "results.png").stat().st_size > 1000
    assert "6 episodes" in capsys.readouterr().out


def test_an_interrupted_run_resumes_without_recomputing(tmp_path):
    assert _bench(tmp_path, "--trials", "2") == 0
    first = read_rows(tmp_path / "trials.csv")
    # Simulate a crash in the middle of writing a row.
    with (tmp_path / "trials.csv").open("a") as handle:
        handle.write("darss,6,2,123,1,")
    assert len(read_rows(tmp_path / "trials.csv")) == 4  # the torn line is ignored
    assert _bench(tmp_path, "--trials", "3") == 0
    rows = read_rows(tmp_path / "trials.csv")
    keys = [(r["policy"], r["scene_index"]) for r in rows]
    assert len(rows) == 6 and len(set(keys)) == 6
    assert rows[:4] == first  # the finished episodes were kept, not run again


def test_other_arguments_are_refused_instead_of_mixed(tmp_path, capsys):
    assert _bench(tmp_path, "--trials", "1") == 0
    assert _bench(tmp_path, "--trials", "1", "--seed", "9") == 2
    assert "other seed" in capsys.readouterr().err


@pytest.mark.parametrize("args", [["--policies", "nope", "--objects", "6"],
                                  ["--policies", "darss", "--objects", "six"],
                                  ["--policies", "darss"]])
def test_bad_arguments_exit_2(tmp_path, args, capsys):
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("error:")


def test_the_table_reports_median_and_quartiles_over_successes():
    rows = [{"policy": "p", "n_objects": "6", "success": s, "steps": k, "mean_decision_s": "0.1"}
            for s, k in (("1", "1"), ("1", "2"), ("1", "3"), ("1", "4"), ("0", "12"))]
    summary = summarise(rows, ["p"], [6])
    cell = summary[("p", 6)]
    assert cell["sr"] == 80 and cell["median"] == 2.5 and (cell["q1"], cell["q3"]) == (1.75, 3.25)
    assert "| p | SR | 80% |" in table_markdown(summary, ["p"], [6])
    assert "2.5 (1.75 – 3.25)" in table_markdown(summary, ["p"], [6])
    assert COLUMNS[:len(REQUIRED)] == REQUIRED


def test_a_policy_names_its_sensor_and_the_table_adds_true_success(tmp_path):
    assert main(["--policies", "darss@carmine,darss", "--objects", "6", "--trials", "2",
                 "--workers", "1", "--out", str(tmp_path)]) == 0
    rows = read_rows(tmp_path / "trials.csv")
    assert {r["policy"] for r in rows} == {"darss@carmine", "darss"}
    assert all(r["true_success"] in ("0", "1") for r in rows)
    ideal = [r for r in rows if r["policy"] == "darss"]
    assert all(r["true_success"] == r["success"] for r in ideal)  # exact frames: the same
    table = (tmp_path / "table.md").read_text()
    assert "| darss@carmine | SR |" in table and "True SR" in table


def test_an_unknown_sensor_is_refused(tmp_path, capsys):
    assert main(["--policies", "darss@kinect", "--objects", "6", "--out", str(tmp_path)]) == 2
    assert "unknown sensor model 'kinect'" in capsys.readouterr().err


def test_conditions_regenerate_the_shelves_and_the_rows_account_for_every_step(tmp_path):
    assert main(["--policies", "darss,darss#V=0.7,darss#size=1.5", "--objects", "10",
                 "--trials", "3", "--workers", "1", "--out", str(tmp_path)]) == 0
    rows = read_rows(tmp_path / "trials.csv")
    by = {(r["policy"], r["scene_index"]): r for r in rows}
    for i in ("0", "1", "2"):
        base, low, big = by[("darss", i)], by[("darss#V=0.7", i)], by[("darss#size=1.5", i)]
        # V does not change the shelf; a larger size makes another, more crowded one.
        assert base["floor_cover"] == low["floor_cover"]
        assert float(big["floor_cover"]) > float(base["floor_cover"])
        for r in (base, low, big):
            assert int(r["attempted_actions"]) >= int(r["steps"]) + int(r["refused_attempts"])
            assert int(r["blocked"]) <= int(r["steps"])
            assert all(int(r[k]) == 0 for k in ("knocked", "toppled", "suction_lost",
                                               "off_support", "kinematic_failures"))  # foss
    table = (tmp_path / "table.md").read_text()
    assert "| darss#size=1.5 | SR |" in table and "Refused / blocked" in table
    assert "| Floor |" in table


@pytest.mark.parametrize("label", ["darss#V=1.5", "darss#target=3", "darss#size=9",
                                   "darss#speed=2", "darss#V=fast"])
def test_bad_conditions_are_one_clear_error(tmp_path, label, capsys):
    assert main(["--policies", label, "--objects", "6", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and label in err and "Traceback" not in err


def test_the_bench_on_physics_accounts_for_the_arm(tmp_path, capsys):
    # One 6-object shelf on sim: its row names the robot and counts every attempt the arm
    # made; the table adds the rows only physics has. Resuming on foss is refused.
    args = ["--policies", "darss", "--objects", "6", "--trials", "1", "--workers", "1",
            "--out", str(tmp_path)]
    assert main(["--robot", "sim", *args]) == 0
    (row,) = read_rows(tmp_path / "trials.csv")
    assert row["robot"] == "sim" and int(row["steps"]) >= 1
    # Every step and every attempt not made was an attempt; each kinematic failure too.
    attempted = int(row["attempted_actions"])
    assert attempted >= int(row["steps"]) + int(row["refused_attempts"])
    assert attempted >= int(row["kinematic_failures"])
    table = (tmp_path / "table.md").read_text()
    for label in ("Kinematic failures", "Knocked / toppled", "Lost / off support",
                  "Wall / step"):
        assert f"|  | {label} |" in table
    capsys.readouterr()
    assert main(["--robot", "foss", *args]) == 2
    assert "other robot" in capsys.readouterr().err
