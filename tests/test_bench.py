"""`pregrasp bench` (issue #7): protocol, runners, resume, report, bad input.

One small real run (Table 2, food_container and stapler, 3 poses, both planners, physics) is made
once for the module and checked from several sides; the runner's fault handling is tested with
the fake trial functions of `bench_fakes` (through the documented `trial_fn` hook), in seconds.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

import bench_fakes
from pregrasp.bench.paper import BenchDataError, load_paper_tables, parse_paper_tables
from pregrasp.bench.progress import Progress
from pregrasp.bench.protocol import TABLE2_OBJECTS, PoseRegion, right_arm_reaches, sample_poses
from pregrasp.bench.report import build_report
from pregrasp.bench.results_file import ResultsFileError, ResultsWriter, read_results
from pregrasp.bench.runner import LocalRunner, RayRunner, RayUnavailableError, import_ray, run_bench
from pregrasp.bench.tables import TABLE_SPECS
from pregrasp.bench.trials import TrialSpec, record_key, without_run_fields
from pregrasp.cli import main
from pregrasp.world.objects import library_spec, load_library_object
from pregrasp.world.scene import scene_for

ROOT = Path(__file__).resolve().parents[1]
OBJECTS = "food_container,stapler"  # two fast to plan and simulate (their far-right pose 0 the slowest: 30-80 s)
POSES = 3
# a wall-clock safety net no plan of the small run reaches even on a loaded machine: its plans end
# by their count budgets, so that two runs (local, Ray) give the same lines (a failing food
# container plan with the category fallback took 40-80 s, near the default 120 s under load)
SMALL = ["bench", "--table", "2", "--objects", OBJECTS, "--poses", str(POSES), "--workers", "2", "--budget", "600"]
TIME_FIELDS = ("mean_s", "median_s", "physics_mean_s", "replan_mean_s")


def run_cli(argv: list[str]) -> tuple[int, dict, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    text = out.getvalue().strip()
    return code, (json.loads(text) if text.startswith("{") else {}), err.getvalue()


def lines_of(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def untimed(report: dict) -> dict:
    """The report without what depends on the machine: times and the run's settings."""
    strip = lambda row: {k: v for k, v in row.items() if k not in TIME_FIELDS}  # noqa: E731
    ratios = [{**r, "mean_s": None} for r in report["ratios"]]
    return {"rows": [strip(r) for r in report["rows"]], "object_rows": [strip(r) for r in report["object_rows"]],
            "counts": strip(report["counts"]), "ratios": ratios}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """The small real run, made once: (results path, --json report, stderr)."""
    folder = tmp_path_factory.mktemp("bench")
    out = folder / "small.jsonl"
    t0 = time.perf_counter()
    code, report, err = run_cli([*SMALL, "--out", str(out), "--json"])
    assert code == 0, err
    report["_seconds"] = time.perf_counter() - t0
    return out, report, err


# ------------------------------------------------------------------------------------------
# the real small run


def test_small_run_writes_one_line_per_trial(small_run):
    out, report, _ = small_run
    records = lines_of(out)
    assert len(records) == 2 * POSES * 2  # objects x poses x planners
    assert len({record_key(r) for r in records}) == len(records)
    for r in records:
        assert r["status"] == "ok", r["failure"]
        assert {"object", "pose_index", "pose", "seed", "strategy", "variant", "plan", "physics", "timings_s", "failure",
                "physics_time_s"} <= set(r)
        assert set(r["timings_s"]) == {"pregrasp", "grasp", "trajectory", "total"}
        if r["plan"]["success"]:
            assert r["physics"] is not None and r["physics_time_s"] > 0
            assert r["replan_time_s"] >= 0.0  # the closed loop's re-planning, apart from the physics time
        else:
            assert r["physics"] is None and r["failure"]
    # every planner saw the same poses
    poses = {(r["object"], r["pose_index"]): set() for r in records}
    for r in records:
        poses[(r["object"], r["pose_index"])].add(json.dumps(r["pose"]))
    assert all(len(v) == 1 for v in poses.values())


def test_small_run_report_counts_equal_the_jsonl(small_run):
    out, report, _ = small_run
    records = lines_of(out)
    assert report["counts"]["trials"] == len(records)
    for row in report["rows"]:
        for key in ("category", "objects", "strategy", "trials", "plan_success", "physics_success", "mean_s", "median_s"):
            assert key in row
        assert set(row["mean_s"]) == set(row["median_s"]) == {"pregrasp", "grasp", "trajectory", "total"}
        mine = [r for r in records if r["object"] in row["objects"] and r["strategy"] == row["strategy"] and r["variant"] == row["variant"]]
        assert row["trials"] == len(mine)
        assert row["plan_success"] == sum(r["plan"]["success"] for r in mine)
        assert row["physics_success"] == sum(bool(r["physics"] and r["physics"]["success"]) for r in mine)
        assert row["disturbance_success"] == sum(bool(r["physics"] and r["physics"]["success"] and r["physics"]["disturbance_ok"]) for r in mine)
        totals = [r["timings_s"]["total"] for r in mine]
        assert math.isclose(row["mean_s"]["total"], sum(totals) / len(totals))
        assert row["paper"] is not None and row["paper"]["out_of"] >= 36
    categories = {row["category"] for row in report["rows"]}
    assert categories == {"light_box", "heavy_box", "total"}
    assert {r["name"] for r in report["ratios"]} == {"direct/pregrasp (categories)"}


def test_small_run_report_files_and_plots(small_run):
    out, report, _ = small_run
    stem = out.with_suffix("")
    assert json.loads(stem.with_suffix(".json").read_text())["rows"] == report["rows"]
    markdown = stem.with_suffix(".md").read_text()
    assert "| O1 |" in markdown and "Direct grasp" in markdown and "paper" in markdown
    for suffix in ("_success.png", "_times.png"):
        png = out.with_name(out.stem + suffix)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert report["settings"]["command"].startswith("pregrasp bench --table 2 --objects food_container,stapler --poses 3")
    print(f"\nsmall bench run: {report['_seconds']:.0f} s")


def test_resume_after_an_interruption_gives_the_same_report(small_run, tmp_path):
    """A run killed while writing a line: the file keeps every finished trial, the partial line is
    ignored, and --resume runs only the missing trial, giving the uninterrupted run's report."""
    out, report, _ = small_run
    records = lines_of(out)
    cheapest = min((r for r in records if r["object"] == "food_container" and r["strategy"] == "pregrasp"),
                   key=lambda r: r["trial_time_s"])
    kept = [r for r in records if r is not cheapest]
    cut = tmp_path / "cut.jsonl"
    partial = json.dumps(cheapest)
    cut.write_text("".join(json.dumps(r) + "\n" for r in kept) + partial[: len(partial) // 2])
    assert len(read_results(cut).records) == len(kept) and read_results(cut).truncated

    code, resumed, err = run_cli([*SMALL, "--out", str(cut), "--resume", "--json"])
    assert code == 0, err
    assert resumed["settings"]["reused_trials"] == len(kept) and resumed["settings"]["ran_trials"] == 1
    again = lines_of(cut)  # the partial line is gone, every line is whole
    assert len(again) == len(records)
    assert without_run_fields(again[-1]) == without_run_fields(cheapest)
    assert untimed(resumed) == untimed(report)

    # nothing left to run: the same report at once
    code, done, _ = run_cli([*SMALL, "--out", str(cut), "--resume", "--json"])
    assert code == 0 and done["settings"]["ran_trials"] == 0 and untimed(done) == untimed(report)


def test_ray_runner_gives_the_same_lines(small_run, tmp_path, monkeypatch):
    """The same protocol on a local Ray instance (2 CPUs, started and stopped here) gives the
    same JSONL lines as the local runner, everything but the timings; faults are recorded."""
    ray = pytest.importorskip("ray")
    out, _, _ = small_run
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]))
    temp = tempfile.mkdtemp(prefix="ray")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=temp, log_to_driver=False)
    try:
        ray_out = tmp_path / "ray.jsonl"
        code, _, err = run_cli([*SMALL, "--out", str(ray_out), "--ray", "auto", "--json"])
        assert code == 0, err
        # the Ray runner records a trial that raises, hangs or kills its actor, and goes on
        faults = run_bench(fake_specs(6), tmp_path / "faults.jsonl", resume=False,
                           runner=RayRunner("auto", 2, bench_fakes.faulty_fake_trial, timeout=lambda s: 4.0))
        assert [r["status"] for r in faults.records] == ["ok", "error", "timeout", "crash", "ok", "ok"]
    finally:
        ray.shutdown()
        shutil.rmtree(temp, ignore_errors=True)
    local = {record_key(r): r for r in lines_of(out)}
    remote = {record_key(r): r for r in lines_of(ray_out)}
    assert set(local) == set(remote)
    assert all(r["run"]["runner"] == "ray" for r in remote.values())
    for key in local:
        assert without_run_fields(remote[key]) == without_run_fields(local[key]), key


# ------------------------------------------------------------------------------------------
# the protocol


def test_poses_lie_in_the_region_and_are_reachable():
    scene = scene_for(load_library_object("cd"))
    region = PoseRegion.paper(scene)
    poses = sample_poses(scene, 3, seed=0)
    assert region.y_max - region.y_min == pytest.approx(1.2) and region.x_max - region.x_min == pytest.approx(0.6)
    assert (region.y_min + region.y_max) / 2 == pytest.approx(-0.4)
    for pose in poses:
        assert region.x_min <= pose.x <= region.x_max and region.y_min <= pose.y <= region.y_max
        scene.check_pose(pose)
        assert right_arm_reaches(scene, pose)
    # fewer poses are the first of more (resume keys trials by pose index and seed)
    assert sample_poses(scene, 2, seed=0) == poses[:2]
    assert sample_poses(scene, 2, seed=1) != poses[:2]


def test_table_specs_and_paper_data_agree_with_the_library():
    paper = load_paper_tables()
    assert sorted(o for c in paper.categories.values() for o in c.objects) == sorted(TABLE2_OBJECTS)
    for category in paper.categories.values():
        assert all(library_spec(o).category == category.id for o in category.objects)
    assert paper.row(2, "total", "pregrasp").successes == 142 and paper.row(4, "total", "pregrasp").successes == 129
    assert paper.row(5, "flat", "pregrasp").assigned == "light_box"
    assert [a.name for a in TABLE_SPECS[4].main_arms()] == ["single_class/pregrasp"]
    assert {a.variant for a in TABLE_SPECS[5].main_arms()} == {"misclassified"}
    assert TABLE_SPECS[4].time_cap_s < paper.table4_time_cap_s


def test_paper_data_is_validated_naming_file_and_field():
    import tomllib

    from pregrasp.bench.paper import PAPER_FILE

    data = tomllib.loads(PAPER_FILE.read_text())
    data["table2"]["rows"][0]["successes"] = 99
    with pytest.raises(BenchDataError, match=r"paper_tables.toml: \[table2.rows\[0\].successes\]"):
        parse_paper_tables(data)
    data = tomllib.loads(PAPER_FILE.read_text())
    data["table4"]["rows"][1]["mean_s"]["grasp"] = -1
    with pytest.raises(BenchDataError, match=r"table4.rows\[1\].mean_s.grasp"):
        parse_paper_tables(data)
    data = tomllib.loads(PAPER_FILE.read_text())
    data["table5"]["rows"][-1]["successes"] = 80
    with pytest.raises(BenchDataError, match="not the sum"):
        parse_paper_tables(data)


# ------------------------------------------------------------------------------------------
# the runner: faults, interruption, the results file


fake_specs = bench_fakes.fake_specs


def test_a_trial_that_raises_hangs_or_kills_its_worker_is_recorded_and_the_run_goes_on(tmp_path):
    out = tmp_path / "faults.jsonl"
    specs = fake_specs(6)
    outcome = run_bench(specs, out, resume=False, runner=LocalRunner(2, bench_fakes.faulty_fake_trial, timeout=lambda s: 4.0))
    by_pose = {r["pose_index"]: r for r in outcome.records}
    assert [by_pose[i]["status"] for i in range(6)] == ["ok", "error", "timeout", "crash", "ok", "ok"]
    assert "ValueError: injected error" in by_pose[1]["failure"] and "bench_fakes.py" in by_pose[1]["failure"]
    assert "hard time limit" in by_pose[2]["failure"] and "exit code 3" in by_pose[3]["failure"]
    assert len(lines_of(out)) == 6
    report = build_report(TABLE_SPECS[2], outcome.records, objects=["cd"], poses=6, seed=0)
    row = next(r for r in report["rows"] if r["category"] == "total" and r["strategy"] == "pregrasp")
    assert row["failed_runs"] == {"error": 1, "timeout": 1, "crash": 1} and row["timed_trials"] == 3


def test_the_trial_hook_of_the_command_records_a_raising_trial(tmp_path):
    from pregrasp.cli import build_parser
    from pregrasp.commands.bench import execute

    out = tmp_path / "hook.jsonl"
    args = build_parser().parse_args(["bench", "--objects", "cd", "--poses", "2", "--workers", "1", "--out", str(out)])
    result = execute(args, trial_fn=bench_fakes.raising_trial)
    records = lines_of(out)
    assert len(records) == 4
    failed = [r for r in records if r["status"] == "error"]
    assert len(failed) == 1 and failed[0]["pose_index"] == 1 and "injected failure" in failed[0]["failure"]
    assert result.payload["counts"]["failed_runs"]["error"] == 1


_IMPORT_PATHS = f"import sys; sys.path[:0] = [{str(ROOT)!r}, {str(Path(__file__).parent)!r}]\n"
"""First line of a script run in its own interpreter: pregrasp and `bench_fakes` importable."""


def test_a_killed_run_keeps_every_finished_trial_and_resumes(tmp_path):
    out = tmp_path / "killed.jsonl"
    script = (_IMPORT_PATHS +
              "import bench_fakes\n"
              "from pregrasp.bench.runner import LocalRunner, run_bench\n"
              f"run_bench(bench_fakes.fake_specs(40), {str(out)!r}, resume=False, runner=LocalRunner(2, bench_fakes.slow_fake_trial))\n")
    process = subprocess.Popen([sys.executable, "-c", script], start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and (not out.exists() or len(out.read_bytes().splitlines()) < 4):
        time.sleep(0.1)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    done = read_results(out).records
    assert 4 <= len(done) < 40
    outcome = run_bench(fake_specs(40), out, resume=True, runner=LocalRunner(2, bench_fakes.fake_trial))
    assert outcome.reused == len(done) and outcome.ran == 40 - len(done)
    assert sorted(r["pose_index"] for r in lines_of(out)) == list(range(40))


def test_local_workers_run_numerics_on_one_thread_even_when_the_main_module_loaded_numpy(tmp_path):
    """A spawned worker imports the parent's main module first (`pregrasp.cli` loads numpy and
    its BLAS pool): the worker must still run one BLAS thread, as two workers on two cores
    otherwise fight over them (the CD's direct search ran 2.2x slower)."""
    out = tmp_path / "threads.jsonl"
    script = tmp_path / "main_with_numpy.py"
    script.write_text(_IMPORT_PATHS +
                      "import numpy\n"
                      "import bench_fakes\n"
                      "from pregrasp.bench.runner import LocalRunner, run_bench\n"
                      "if __name__ == '__main__':\n"
                      f"    run_bench(bench_fakes.fake_specs(2), {str(out)!r}, resume=False, runner=LocalRunner(2, bench_fakes.blas_threads_trial))\n")
    subprocess.run([sys.executable, str(script)], check=True, timeout=120)
    threads = [r["blas_threads"] for r in lines_of(out)]
    assert len(threads) == 2 and all(t and set(t) == {1} for t in threads), threads


def test_results_file_reading(tmp_path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path, fresh=True) as writer:
        writer.append({"a": 1})
        writer.append({"a": 2})
    assert read_results(path).records == [{"a": 1}, {"a": 2}]
    path.write_text('{"a": 1}\n{"a": 2}\n{"a": 3')  # cut mid-line
    read = read_results(path)
    assert read.records == [{"a": 1}, {"a": 2}] and read.truncated
    with ResultsWriter(path, fresh=False, valid_bytes=read.valid_bytes) as writer:
        writer.append({"a": 4})
    assert lines_of(path) == [{"a": 1}, {"a": 2}, {"a": 4}]
    path.write_text('{"a": 1}\nnot json\n{"a": 2}\n')
    with pytest.raises(ResultsFileError, match="line 2"):
        read_results(path)


def test_resume_refuses_trials_run_with_other_settings(tmp_path):
    out = tmp_path / "settings.jsonl"
    run_bench(fake_specs(2), out, resume=False, runner=LocalRunner(1, bench_fakes.fake_trial))
    other = [TrialSpec(**{**s.__dict__, "budget_s": 60.0}) for s in fake_specs(2)]
    with pytest.raises(ResultsFileError, match="settings"):
        run_bench(other, out, resume=True, runner=LocalRunner(1, bench_fakes.fake_trial))


def test_a_kinematic_trial_names_its_setting_and_round_trips():
    """`--kinematic` trials carry the setting (so a resume never mixes them with checked ones);
    default trials keep the settings files from before the option have."""
    default, = fake_specs(1)
    kinematic = TrialSpec(**{**default.__dict__, "kinematic": True})
    assert "kinematic" not in default.settings() and kinematic.settings()["kinematic"] is True
    assert TrialSpec.from_dict(kinematic.to_dict()) == kinematic
    assert TrialSpec.from_dict({k: v for k, v in default.to_dict().items() if k != "kinematic"}) == default


def test_progress_lines_and_bar():
    stream = io.StringIO()
    progress = Progress(stream=stream, tty=False)
    progress.start(2, [])
    progress.update(bench_fakes.fake_record(fake_specs(1)[0]))
    progress.finish()
    text = stream.getvalue()
    assert "cd pose 0 categories/pregrasp" in text and "1/2 trials" in text and "ETA" in text and "done" in text
    bar = io.StringIO()
    progress = Progress(stream=bar, tty=True)
    progress.start(4, [])
    progress.update(bench_fakes.fake_record(fake_specs(1)[0]))
    assert "\r" in bar.getvalue() and "[######" in bar.getvalue() and "ETA" in bar.getvalue()


# ------------------------------------------------------------------------------------------
# bad input: one line, exit 2, nothing written


@pytest.mark.parametrize("table, names", [
    (4, {"single_class/categories (pregrasp)"}),
    (5, {"direct/pregrasp (misclassified)", "misclassified/categories (pregrasp)", "misclassified/categories (direct)"}),
])
def test_tables_4_and_5_rows_and_ratios(table, names, tmp_path):
    """Tables 4 and 5 through the command with the fake trial (the arms, the reference rows, the
    paper's numbers beside ours and the ratios of §7.1/§7.2)."""
    from pregrasp.cli import build_parser
    from pregrasp.commands.bench import execute

    out = tmp_path / f"t{table}.jsonl"
    args = build_parser().parse_args(["bench", "--table", str(table), "--objects", "cd,stapler", "--poses", "2", "--workers", "1",
                                      "--out", str(out)])
    report = execute(args, trial_fn=bench_fakes.fake_trial).payload
    arms = {(r["variant"], r["strategy"], r["reference"]) for r in report["rows"]}
    assert arms == {(a.variant, a.strategy, a.reference) for a in TABLE_SPECS[table].arms}
    assert {r["name"] for r in report["ratios"]} == names
    assert len(lines_of(out)) == 2 * 2 * len(TABLE_SPECS[table].arms)
    single = next(r for r in report["rows"] if r["category"] == "flat" and not r["reference"] and r["strategy"] == "pregrasp")
    assert single["paper"]["successes"] == {4: 27, 5: 22}[table]
    reference = next(r for r in report["rows"] if r["category"] == "flat" and r["reference"])
    assert reference["paper"]["successes"] == 36  # Table 2's row beside our categories run
    if table == 4:
        assert all(json.loads(line)["settings"]["budget_s"] == (TABLE_SPECS[4].time_cap_s if json.loads(line)["variant"] == "single_class"
                                                               else 120.0) for line in out.read_text().splitlines())
        ratio = next(r for r in report["ratios"] if r["category"] == "total")
        assert ratio["mean_s"]["grasp"]["paper"] == pytest.approx(((124.0 + 10.6) / 2) / ((2.0 + 15.2) / 2))
    else:
        assert single["assigned_category"] == "light_box"


@pytest.mark.parametrize("argv, message", [
    (["--table", "3"], "invalid choice"),
    (["--objects", "cd,teapot"], "unknown test object 'teapot'"),
    (["--poses", "0"], "must be positive"),
    (["--out", "no/such/folder/r.jsonl"], "does not exist"),
    (["--out", "r.txt"], "must end in .jsonl"),
    (["--resume", "--force"], "contradict"),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(["bench", *argv])
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_existing_out_needs_resume_or_force(tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    out.write_text("")
    assert main(["bench", "--objects", "cd", "--out", str(out)]) == 2
    assert "pass --resume" in capsys.readouterr().err
    (tmp_path / "s.md").write_text("old report")
    assert main(["bench", "--objects", "cd", "--out", str(tmp_path / "s.jsonl")]) == 2
    assert "s.md exists" in capsys.readouterr().err


def test_ray_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(RayUnavailableError, match=r"pip install 'pregrasp\[ray\]'"):
        import_ray()


def test_report_counts_plans_made_with_another_categorys_templates():
    """`category_fallback`: found plans whose stats name a fallback category; failed plans and
    plans of the classified category do not count; the Markdown shows the count per row."""
    from pregrasp.bench.report import report_markdown, summarize

    specs = bench_fakes.fake_specs(4, "cd")
    records = [bench_fakes.fake_record(s) for s in specs]
    records = [{**r, "variant": "misclassified", "plan": {**r["plan"], "stats": {"category_fallback": "flat"}}} for r in records]
    found = sum(1 for r in records if r["plan"]["success"])
    assert 0 < found < len(records) and summarize(records)["category_fallback"] == found
    records[0]["plan"]["stats"] = {}
    assert summarize(records)["category_fallback"] == found - records[0]["plan"]["success"]
    report = build_report(TABLE_SPECS[5].without_reference(), records, objects=["cd"], poses=4, seed=0)
    row = next(r for r in report["rows"] if r["category"] == "total" and r["strategy"] == "pregrasp")
    assert row["category_fallback"] == summarize(records)["category_fallback"]
    assert "| other category |" in report_markdown(report)
