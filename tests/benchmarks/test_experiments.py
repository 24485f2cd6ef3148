"""benchmarks/experiments.py: every experiment end to end at ``--budget smoke`` (one Hydra
multirun each, on the joblib launcher's two workers), its result files, aggregates and figures;
a rerun resumes its runs; the SLURM launcher config composes; bad input is refused before
anything is written."""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from experiments import EXPERIMENTS, TABLE1_AGENTS, ExperimentError, check_runs, main  # noqa: E402

SMOKE = ["--budget", "smoke", "--jobs", "2", "--launcher", "joblib"]
CURVES = ("fig3a", "fig3b", "fig3c", "fig4a", "fig4b", "fig4c")
# env steps of a smoke run: 3 updates of the budget's batch
FRAMES = {"craft": 3 * 800, "maze": 3 * 800, "cliff": 3 * 200}
# the curriculum groups' (length bound, weighting)
CURRICULA = {"default": (True, True), "no_length": (False, True), "no_weight": (True, False),
             "none": (False, False)}  # fmt: skip


def digest(folder: Path) -> dict[str, str]:
    return {str(f.relative_to(folder)): hashlib.sha1(f.read_bytes()).hexdigest()
            for f in sorted(folder.rglob("*")) if f.is_file()}  # fmt: skip


def read(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """Every experiment at the smoke budget, under one root: (root, the last lines)."""
    root = tmp_path_factory.mktemp("experiments")
    threads = torch.get_num_threads()
    try:
        lines = main(["all", *SMOKE, "--root", str(root)])
    finally:
        torch.set_num_threads(threads)  # table1's runs set this process's threads
    return root, lines


def copy_of(smoke, tmp_path: Path, name: str) -> Path:
    """A root holding a copy of one experiment's folders (for the tests that rerun it)."""
    root, _ = smoke
    for part in ("results", "runs"):
        shutil.copytree(root / part / f"{name}_fast", tmp_path / part / f"{name}_fast")
    return tmp_path


@pytest.mark.parametrize("name", CURVES)
def test_each_run_its_tables_and_the_figure(smoke, name):
    root, lines = smoke
    exp = EXPERIMENTS[name]
    results = root / "results" / f"{name}_fast"
    manifest = read(results / "manifest.json")
    assert (manifest["experiment"], manifest["recipe"], manifest["budget"], manifest["seeds"]) == (
        name, "fast", "smoke", [0]
    )  # fmt: skip
    assert read(root / "runs" / f"{name}_fast" / "manifest.json") == manifest
    files = {f.name for f in results.glob("*_seed*.json")}
    assert files == {f"{arm}_seed0.json" for arm in exp.arms}
    for arm, spec in exp.arms.items():
        run = read(results / f"{arm}_seed0.json")
        cfg = run["config"]
        assert (run["arm"], run["seed"], cfg["seed"], cfg["env"]["name"]) == (arm, 0, 0, exp.world)
        assert cfg["recipe"] == ("cliff" if exp.world == "cliff" else "fast")
        assert (run["updates"], run["frames"], run["calls"]) == (3, FRAMES[exp.world], 1)
        assert cfg["agent"]["name"] == spec.groups["agent"] and cfg["threads"] == 1
        flags = CURRICULA.get(spec.groups.get("curriculum", "default"))
        assert (cfg["curriculum"]["length_bound"], cfg["curriculum"]["weighting"]) == flags
        for key, value in spec.values.items():  # the arm's own settings reached the run
            node = cfg
            for part in key.split("."):
                node = node[part]
            assert node == (None if value == "null" else value)
        assert len(run["final"]["per_task"]) == (4 if exp.world == "cliff" else 10)
        assert Path(run["run_dir"]) == root / "runs" / f"{name}_fast" / f"{arm}_seed0"
    curves = pd.read_csv(results / "curves.csv")
    final = pd.read_csv(results / "final.csv")
    assert list(curves.arm.unique()) == list(final.arm) == list(exp.arms)
    assert (final.runs == 1).all() and (final.mean_low <= final["mean"] + 1e-9).all()
    assert final.set_index("arm").paper.dropna().to_dict() == {
        a: s.paper for a, s in exp.arms.items() if s.paper is not None
    }
    stem = root / "figures" / f"{exp.artefact}_fast"
    assert stem.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = stem.with_suffix(".svg").read_text()
    assert ("env steps" if exp.x == "frames" else "training episodes") in svg
    assert all(spec.label in svg for spec in exp.arms.values())
    if "q_automaton" in exp.arms:
        assert "best evaluation per seed" in svg
    if name in ("fig3a", "fig4a", "fig4b"):  # the paper's values, dashed
        assert "0.89 (" in svg
    line = next(x for x in lines if x.startswith(f"{name} (fast, smoke): "))
    assert all(f"{arm} " in line for arm in exp.arms)


def test_fig4c_colours_tasks_by_length_and_steps_l_max(smoke):
    root, _ = smoke
    results = root / "results" / "fig4c_fast"
    run = read(results / "modular_seed0.json")
    assert [r["update"] for r in run["curve"]] == [2] and run["curve"][0]["l_max"] >= 1
    tasks = pd.read_csv(results / "tasks.csv")
    lengths = tasks.groupby("task").length.first().to_dict()
    assert lengths["make plank"] == 2 and lengths["get gem"] == 5 and len(lengths) == 10
    svg = (root / "figures" / "fig4c_tasks_fast.svg").read_text()
    assert all(f"sketch length {n}" in svg for n in (2, 3, 4, 5)) and "curriculum l_max" in svg


def test_table1_has_every_agent_and_the_papers_values(smoke):
    root, lines = smoke
    results = root / "results" / "table1_fast"
    assert {f.name for f in results.glob("*_seed*.json")} == {
        f"{a}_seed0.json" for a in TABLE1_AGENTS
    }
    table = (root / "figures" / "table1_fast.md").read_text()
    rows = [r for r in table.splitlines() if r.startswith("| ") and "agent" not in r]
    assert [r.split(" | ")[0][2:] for r in rows] == list(TABLE1_AGENTS)
    assert "(0.89)" in rows[0] and "(0.77)" in rows[0] and "(0.76)" in rows[0]
    authors = read(results / "modular_seed0.json")["multitask_authors"]
    assert rows[0].split(" | ")[2] == f"{authors:.2f}"  # the authors' way, beside ours
    assert "option_critic zero-shot: — (it never reads a sketch)" in table
    long = pd.read_csv(results / "table1.csv")
    assert set(long[long.agent == "modular"].column) == {"multitask", "zero-shot", "adaptation"}
    assert "zero-shot" not in set(long[long.agent == "independent"].column)
    assert lines[-1].startswith("table1 (fast, smoke): modular multitask ")


def test_a_rerun_of_table1_aggregates_its_result_files_again(smoke, tmp_path):
    root = copy_of(smoke, tmp_path, "table1")
    (root / "figures").mkdir()
    line = main(["table1", *SMOKE, "--root", str(root)])[-1]
    assert line.startswith("table1 (fast, smoke): modular multitask ")
    assert (root / "figures" / "table1_fast.md").is_file()
    with pytest.raises(SystemExit, match=r"another config \(env.n_envs: '16' -> '8'\)"):
        main(["table1", *SMOKE, "--root", str(root), "env.n_envs=8"])


def test_a_partial_table1_has_the_finished_runs_and_names_the_others(smoke, tmp_path):
    root = copy_of(smoke, tmp_path, "table1")
    (root / "figures").mkdir()
    (root / "results" / "table1_fast" / "joint_seed0.json").unlink()
    with pytest.raises(SystemExit, match=r"no result for \['joint_seed0'\]"):
        main(["table1", *SMOKE, "--aggregate-only", "--root", str(root)])
    line = main(["table1", *SMOKE, "--aggregate-only", "--arms", "modular", "--root",
                 str(root)])[-1]  # fmt: skip
    assert line.startswith("table1 (fast, smoke): modular multitask ")
    table = (root / "figures" / "table1_fast.md").read_text()
    agents = [r.split(" | ")[0][2:] for r in table.splitlines() if r.startswith("| ")][1:]
    assert agents == ["modular", "independent", "option_critic"]
    assert "Not finished yet: joint_seed0." in table


def test_table1_arms_runs_only_the_named_agents(tmp_path, monkeypatch):
    import experiments

    ran = []
    monkeypatch.setattr(experiments, "_generalize", lambda argv: ran.append(argv))
    monkeypatch.setattr(experiments, "aggregate_table1", lambda *a, **k: "aggregated")
    main(["table1", *SMOKE, "--jobs", "1", "--seeds", "0,1", "--arms", "joint,option_critic",
          "--root", str(tmp_path)])  # fmt: skip
    chosen = [(a[a.index("--agents") + 1], a[a.index("--seeds") + 1]) for a in ran]
    assert chosen == [("joint", "0"), ("joint", "1"), ("option_critic", "0"),
                      ("option_critic", "1")]  # fmt: skip
    manifest = read(tmp_path / "results" / "table1_fast" / "manifest.json")
    assert manifest["experiment"] == "table1" and manifest["seeds"] == [0, 1]


def test_table1_population_runs_each_agents_missing_seeds_in_one_call(tmp_path, monkeypatch):
    import experiments

    ran = []
    monkeypatch.setattr(experiments, "_generalize", lambda argv: ran.append(argv))
    monkeypatch.setattr(experiments, "aggregate_table1", lambda *a, **k: "aggregated")
    results = tmp_path / "results" / "table1_faithful"
    main(["table1", "--recipe", "faithful", "--budget", "smoke", "--jobs", "1", "--seeds",
          "0,1,2", "--arms", "modular", "--population", "--root", str(tmp_path)])  # fmt: skip
    assert [(a[a.index("--seeds") + 1], "--population" in a) for a in ran] == [("0,1,2", True)]
    (results / "modular_seed1.json").write_text("{}")  # seed 1 finished: the others train
    ran.clear()
    main(["table1", "--recipe", "faithful", "--budget", "smoke", "--jobs", "1", "--seeds",
          "0,1,2", "--arms", "modular,joint", "--population", "--root", str(tmp_path)])  # fmt: skip
    assert [(a[a.index("--agents") + 1], a[a.index("--seeds") + 1]) for a in ran] == [
        ("modular", "0,2"), ("joint", "0,1,2")]  # fmt: skip


def test_a_rerun_resumes_and_a_changed_config_is_refused(smoke, tmp_path):
    root = copy_of(smoke, tmp_path, "fig4c")
    results, runs = root / "results" / "fig4c_fast", root / "runs" / "fig4c_fast"
    before = {**digest(results), **{f"runs/{k}": v for k, v in digest(runs).items()}}
    with pytest.raises(SystemExit, match=r"another config \(loss.gamma: None -> '0.5'\)"):
        main(["fig4c", *SMOKE, "--root", str(root), "loss.gamma=0.5"])
    with pytest.raises(SystemExit, match="holds fig4c .* budget smoke.*not fig4c .*budget full"):
        main(["fig4c", "--budget", "full", "--root", str(root)])
    assert {**digest(results), **{f"runs/{k}": v for k, v in digest(runs).items()}} == before
    # a change the manifest cannot see (a config file edited since): the checkpoint's config
    overrides = read(results / "manifest.json")["overrides"]
    with pytest.raises(ExperimentError, match=r"loss.gamma: 0.9 -> 0.5"):
        check_runs(EXPERIMENTS["fig4c"], "fast", [0], [*overrides, "loss.gamma=0.5"], runs)
    # a longer budget continues the run from its checkpoint
    main(["fig4c", *SMOKE, "--root", str(root), "collector.max_updates=4"])
    run = read(results / "modular_seed0.json")
    assert (run["updates"], run["calls"], run["frames"]) == (4, 2, 4 * 800)
    assert [r["update"] for r in run["curve"]] == [2, 4]
    # the same command again: the run ended at its budget and is left as it is
    result = runs / "modular_seed0" / "result.json"
    written = result.read_bytes()
    main(["fig4c", *SMOKE, "--root", str(root), "collector.max_updates=4"])
    assert result.read_bytes() == written and read(results / "modular_seed0.json")["calls"] == 2
    # a final evaluation of fewer episodes per task than now asked for is run again, alone
    main(["fig4c", *SMOKE, "--root", str(root), "collector.max_updates=4",
          "eval.final_episodes_per_task=3"])  # fmt: skip
    run = read(results / "modular_seed0.json")
    assert (run["updates"], run["calls"], run["frames"]) == (4, 3, 4 * 800)
    assert min(run["final"]["eval_episodes"].values()) >= 3 and run["final"]["complete"]


def test_arms_runs_the_named_arms_only_and_aggregates_every_finished_run(smoke, tmp_path):
    root = copy_of(smoke, tmp_path, "fig3b")
    results, runs = root / "results" / "fig3b_fast", root / "runs" / "fig3b_fast"
    shutil.rmtree(runs / "joint_seed0")
    (results / "joint_seed0.json").unlink()
    # the other runs' folders (Hydra rewrites the sweep's multirun.yaml)
    others = {k: v for k, v in digest(runs).items()
              if not k.startswith("joint_seed0") and k != "multirun.yaml"}  # fmt: skip
    line = main(["fig3b", *SMOKE, "--root", str(root), "--arms", "joint"])[-1]
    assert (results / "joint_seed0.json").is_file() and (runs / "joint_seed0").is_dir()
    assert {k: v for k, v in digest(runs).items() if k in others} == others  # the rest untouched
    assert all(arm in line for arm in ("modular", "joint", "q_automaton"))


def test_a_run_of_one_more_seed_keeps_every_earlier_seed_in_the_aggregate(smoke, tmp_path):
    root = copy_of(smoke, tmp_path, "fig3b")
    results = root / "results" / "fig3b_fast"
    before = pd.read_csv(results / "final.csv").set_index("arm")
    main(["fig3b", *SMOKE, "--root", str(root), "--arms", "joint", "--seeds", "1"])
    after = pd.read_csv(results / "final.csv").set_index("arm")
    assert read(results / "manifest.json")["seeds"] == [0, 1]
    assert after.loc["joint", "runs"] == 2 and (results / "joint_seed1.json").is_file()
    others = [arm for arm in before.index if arm != "joint"]
    pd.testing.assert_frame_equal(after.loc[others], before.loc[others])


def test_a_run_made_outside_the_sweep_joins_it(tmp_path):
    """cliff_multitask.py with the sweep's overrides trains the same config as fig3c's job:
    ``--adopt`` checks it, puts it in the job's folder, and the sweep resumes and counts it."""
    from cliff_multitask import main as cliff_main
    from experiment_specs import budget_overrides

    paths = [o for o in budget_overrides(EXPERIMENTS["fig3c"], "fast", "smoke")
             if o.startswith("env.tasks=")]  # fmt: skip
    overrides = [o for o in budget_overrides(EXPERIMENTS["fig3c"], "fast", "smoke")
                 if o not in paths]  # fmt: skip
    threads = torch.get_num_threads()
    try:
        alone = cliff_main(["--tasks", "path 0,path 1,path 2,path 3", "--eval-episodes", "1",
                            "--eval-envs", "4", "--out", str(tmp_path / "alone"), *overrides,
                            "checkpoint.every=1"])  # fmt: skip
        ckpt = tmp_path / "alone" / "path0_path1_path2_path3" / "checkpoint.pt"
        root = tmp_path / "root"
        sweep = ["fig3c", *SMOKE, "--root", str(root), "--seeds", "0"]
        # the modular run is no joint run: refused, nothing written
        with pytest.raises(SystemExit, match=r"another config \(agent.name: 'modular' -> 'joint'"):
            main([*sweep, "--arms", "joint", "--adopt", f"joint:0={ckpt}"])
        assert not root.exists()
        with pytest.raises(SystemExit, match=r"fig3c runs the arms .* with the seeds \[0\]"):
            main([*sweep, "--adopt", f"modular:1={ckpt}"])
        main([*sweep, "--arms", "modular", "--adopt", f"modular:0={ckpt}"])
        with pytest.raises(SystemExit, match="already holds that job's run; nothing is replaced"):
            main([*sweep, "--arms", "modular", "--adopt", f"modular:0={ckpt}"])
    finally:
        torch.set_num_threads(threads)
    run = read(root / "results" / "fig3c_fast" / "modular_seed0.json")
    assert (run["frames"], run["calls"]) == (alone["frames"], 2)
    assert not (root / "runs" / "fig3c_fast" / ".adopt").exists()


def test_a_finished_runs_result_file_is_adopted_by_another_experiment(smoke, tmp_path):
    """Fig. 3a's modular run has Fig. 4a's full-critic config: its result file is that job's
    result, checked against the job's config, and the sweep does not train it again; another
    arm's config, a file that is not a finished run's, or a job that has its result, is refused
    with nothing written."""
    root, _ = smoke
    src = root / "results" / "fig3a_fast" / "modular_seed0.json"
    joint = root / "results" / "fig3a_fast" / "joint_seed0.json"
    new = tmp_path / "root"
    sweep = ["fig4a", *SMOKE, "--root", str(new), "--seeds", "0"]
    with pytest.raises(
        SystemExit, match=r"another config \(agent.critic: 'task\+state' -> 'state'"
    ):
        main([*sweep, "--arms", "state", "--adopt", f"state:0={src}"])
    with pytest.raises(SystemExit, match=r"another config \(agent.name: 'joint' -> 'modular'"):
        main([*sweep, "--arms", "task_state", "--adopt", f"task_state:0={joint}"])
    manifest = root / "results" / "fig3a_fast" / "manifest.json"
    with pytest.raises(SystemExit, match=r"not the result file of a finished run \(no 'config'"):
        main([*sweep, "--arms", "task_state", "--adopt", f"task_state:0={manifest}"])
    assert not (new / "results" / "fig4a_fast").exists() or not any(
        (new / "results" / "fig4a_fast").glob("*_seed*.json")
    )
    line = main([*sweep, "--arms", "task_state", "--adopt", f"task_state:0={src}"])[-1]
    got = read(new / "results" / "fig4a_fast" / "task_state_seed0.json")
    mine = read(src)
    assert (got["experiment"], got["arm"], got["seed"]) == ("fig4a", "task_state", 0)
    assert got["adopted_from"] == {"path": str(src), "experiment": "fig3a", "arm": "modular",
                                   "seed": 0}  # fmt: skip
    assert (got["final"], got["curve"], got["frames"]) == (mine["final"], mine["curve"],
                                                           mine["frames"])  # fmt: skip
    assert not (new / "runs" / "fig4a_fast" / "task_state_seed0").exists()  # nothing trained
    assert line.startswith("fig4a (fast, smoke): task_state ")
    assert f"task_state {got['final']['completion']:.2f} [" in line
    # a rerun finds the job finished: nothing trained, the same result
    before = digest(new / "results" / "fig4a_fast")
    main([*sweep, "--arms", "task_state"])
    assert not (new / "runs" / "fig4a_fast" / "task_state_seed0").exists()
    assert (
        digest(new / "results" / "fig4a_fast")["task_state_seed0.json"]
        == before["task_state_seed0.json"]
    )
    with pytest.raises(SystemExit, match="already holds that job's run; nothing is replaced"):
        main([*sweep, "--arms", "task_state", "--adopt", f"task_state:0={src}"])


def test_a_folder_of_another_experiment_is_refused(smoke, tmp_path):
    root, _ = smoke
    other = root / "results" / "fig3a_fast"
    before = digest(other)
    with pytest.raises(SystemExit, match="holds fig3a .*not fig4a"):
        main(["fig4a", *SMOKE, "--root", str(tmp_path), "--results", str(other)])
    assert digest(other) == before and not any(tmp_path.iterdir())
    stranger = tmp_path / "mine"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("not an experiment's")
    with pytest.raises(SystemExit, match="has no manifest.json"):
        main(["fig4c", *SMOKE, "--root", str(tmp_path), "--runs", str(stranger)])
    assert digest(tmp_path) == {"mine/notes.txt": digest(stranger)["notes.txt"]}


@pytest.mark.parametrize(
    "argv, message",
    [
        (["fig3c", "--recipe", "faithful"], "the cliff world has one recipe"),
        (["fig4c", "loss.gamma=0.9,0.99"], "is a sweep"),
        (["fig4a", "agent.critic=state"], "agent.critic is set by fig4a itself"),
        (["fig4c", "seed=3"], "seed is set by fig4c itself"),
        (["fig4c", "--aggregate-only"], "has no manifest.json"),
        (
            ["fig3c", "--arms", "joint,q_automaton"],
            r"fig3c has no arm \['q_automaton'\]; its arms: modular, independent, joint",
        ),
        (
            ["table1", "--arms", "joint,q_automaton"],
            r"table1 has no arm \['q_automaton'\]; its arms: modular, joint, independent, "
            "option_critic",
        ),
    ],
)
def test_bad_input_fails_before_writing(tmp_path, argv, message):
    with pytest.raises(SystemExit, match=message):
        main([*argv, *SMOKE, "--root", str(tmp_path)])
    assert not any(tmp_path.iterdir())


def test_an_unknown_experiment_names_the_choices(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        main(["fig9", *SMOKE, "--root", str(tmp_path)])
    assert err.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'fig9'" in err and all(name in err for name in EXPERIMENTS)
    assert not any(tmp_path.iterdir())


def test_the_slurm_launcher_config_composes():
    from experiments import launcher_overrides
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.utils import instantiate

    from torchrl_sketch.train import CONF

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=launcher_overrides("slurm", 8), return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("submitit_launcher.SlurmLauncher")
    assert (launcher.timeout_min, launcher.cpus_per_task, launcher.mem_gb) == (1440, 1, 8)
    assert launcher.array_parallelism == 8 and launcher.partition is None
    assert type(instantiate(launcher)).__name__ == "SlurmLauncher"


def test_the_bootstrap_intervals_are_the_same_on_every_aggregation():
    from experiment_results import interval
    from rliable import metrics

    scores = {
        "a": np.random.default_rng(0).random((3, 10)),
        "b": np.linspace(0, 1, 30).reshape(3, 10),
    }
    first = interval(scores, metrics.aggregate_mean, 200)
    np.random.rand(7)  # whatever else drew from numpy's global generator meanwhile
    again = interval(scores, metrics.aggregate_mean, 200)
    for k in scores:
        np.testing.assert_array_equal(first[1][k], again[1][k])
    assert first[1]["a"][0] < first[0]["a"] < first[1]["a"][1]


def test_population_trains_an_arms_seeds_together_and_a_rerun_resumes(tmp_path):
    """``--population``: fig4c's two seeds as one population (their worlds one batch), each in
    its job's folder with its result file; a rerun leaves the ended runs as they are; runs
    that collect in a thread beside the learner (``collector.overlap=true``) are refused."""
    threads = torch.get_num_threads()
    base = ["fig4c", "--recipe", "faithful", "--budget", "smoke", "--seeds", "0,1",
            "--population", "--root", str(tmp_path)]  # fmt: skip
    try:
        line = main(base)[-1]
        runs = tmp_path / "runs" / "fig4c_faithful"
        results = [read(tmp_path / "results" / "fig4c_faithful" / f"modular_seed{s}.json")
                   for s in (0, 1)]  # fmt: skip
        assert (runs / "modular_population_seeds0-1.pt").is_file()
        assert [r["updates"] for r in results] == [3, 3] and "modular" in line
        assert [r["population"] for r in results] == [[0, 1], [0, 1]]
        assert results[0]["final"]["per_task"] != results[1]["final"]["per_task"] or (
            results[0]["curve"] != results[1]["curve"]
        )
        before = digest(runs / "modular_seed0")
        main(base)
        assert digest(runs / "modular_seed0") == before  # ended: left as it is
        with pytest.raises(SystemExit, match="--population, arm modular: .*overlap=false"):
            main(["fig4c", "--budget", "smoke", "--seeds", "0,1", "--population", "--root",
                  str(tmp_path / "fast"), "collector.overlap=true"])  # fmt: skip
    finally:
        torch.set_num_threads(threads)
