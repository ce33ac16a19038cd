"""Configs compose, grids expand to the paper's sizes, ids are stable, and bad
configs stop with exit code 2 before anything is written."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sweep.__main__ import main
from sweep.config import CONF_DIR, load
from sweep.plan import expand, grid_runs, job_id, run_id

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml"))


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_composes(name):
    cfg = load([f"+experiment={name}"])
    assert cfg.name == name
    assert expand(cfg)


@pytest.mark.parametrize("name,nets", [("cartpole_grid", 2), ("ant_grid", 2), ("tracking_grid", 4)])
@pytest.mark.parametrize("k", [0, 4])
def test_full_grids_are_the_papers_30_topologies_x_20_seeds_per_net(name, nets, k):
    cfg = load([f"+experiment={name}", f"seeds_per_job={k}"])
    runs = grid_runs(cfg)
    jobs = expand(cfg)
    assert len(runs) == 600 * nets == len({r.run_id for r in runs})
    assert sorted(r.run_id for j in jobs for r in j.runs) == sorted(r.run_id for r in runs)
    assert len(jobs) == (600 * nets if k == 0 else 150 * nets)
    assert len(cfg.grid.topologies) == 30


def test_task_brings_its_ppo_settings():
    cart, ant, v4 = (load([f"task={t}"]) for t in ("cartpole", "ant", "ant_v4"))
    assert (cart.ppo.envs, cart.ppo.mini_batches, cart.ppo.value_loss_scale, cart.ppo.updates) == (512, 1, 2.0, 100)
    assert (ant.ppo.envs, ant.ppo.mini_batches, ant.ppo.value_loss_scale, ant.ppo.grad_norm_clip) == (4096, 2, 1.0, 0.0)
    assert v4.ppo == ant.ppo
    assert load(["+experiment=tracking_grid"]).grid.nets == ["sg", "sg_wide", "lsg_fixed", "lsg"]


def test_command_line_contract(tmp_path):
    cfg = load(["task=ant_v4", "grid.topologies=[[64],[64,64]]", "grid.nets=[ann,snn]", "seeds=5",
                "snn.decay=0.3", "snn.threshold=0.6", "snn.surrogate=sigmoid", "snn.width=0.4",
                "ppo.updates=7", "ppo.envs=32", f"results_dir={tmp_path}/x", "dry_run=true",
                "report=false", "seeds_per_job=2", "executor=local", "executor.workers=3",
                "device=cpu", "max_attempts=4"])
    assert cfg.task.name == "ant_v4" and cfg.grid.topologies == [[64], [64, 64]]
    assert (cfg.seeds, cfg.snn.decay, cfg.snn.threshold, cfg.snn.surrogate, cfg.snn.width) == (5, 0.3, 0.6, "sigmoid", 0.4)
    assert (cfg.ppo.updates, cfg.ppo.envs, cfg.seeds_per_job, cfg.executor.workers, cfg.max_attempts) == (7, 32, 2, 3, 4)
    assert cfg.results_dir == f"{tmp_path}/x" and cfg.dry_run and not cfg.report
    jobs = expand(cfg)
    assert {"ant_v4.ann.64x64.s0-1", "ant_v4.ann.64x64.s2-3", "ant_v4.ann.64x64.s4"} <= {j.job_id for j in jobs}
    assert len(jobs) == 2 * 2 * 3
    assert jobs[0].spec["snn"]["decay"] == 0.3 and jobs[0].spec["ppo"]["updates"] == 7


def test_job_ids_are_stable_and_run_ids_ignore_grouping():
    cfg = load(["+experiment=cartpole_grid", "seeds_per_job=4"])
    first, again = expand(cfg), expand(load(["+experiment=cartpole_grid", "seeds_per_job=4"]))
    assert [j.job_id for j in first] == [j.job_id for j in again]
    # a resumed sweep re-forms exactly the jobs that did not finish
    finished = {r.run_id for j in first[::3] for r in j.runs}
    rest = expand(cfg, finished)
    assert [j.job_id for j in rest] == [j.job_id for j in first if j not in first[::3]]
    # the same runs whatever the grouping
    one = load(["+experiment=cartpole_grid", "seeds_per_job=1"])
    assert {r.run_id for j in expand(one) for r in j.runs} == {r.run_id for j in first for r in j.runs}
    assert run_id("cartpole", "snn", [64, 64], 3) == "cartpole.snn.64x64.s3"
    assert job_id("cartpole", "snn", [64], [0, 1, 2, 3]) == "cartpole.snn.64.s0-3"
    assert job_id("cartpole", "snn", [64], [0, 2]) == "cartpole.snn.64.s0_2"


def test_grids_dispatch_in_seed_rounds_longest_first_within_a_round():
    cfg = load(["+experiment=cartpole_grid"])
    jobs = expand(cfg)
    rounds = [j.member_seeds[0] for j in jobs]
    assert rounds == sorted(rounds) and rounds[:60] == [0] * 60 and rounds[-60:] == [19] * 60
    first = jobs[:60]
    assert [j.cost for j in first] == sorted((j.cost for j in first), reverse=True)
    assert first[0].job_id == "cartpole.snn.1024x1024.s0"
    # A resumed grid finishes the round it was in before starting the next.
    done = {r.run_id for j in jobs[:90] for r in j.runs}
    rest = expand(cfg, done)
    assert [j.member_seeds[0] for j in rest[:30]] == [1] * 30 and rest[30].member_seeds == [2]
    longest = expand(load(["+experiment=cartpole_grid", "grid.order=longest"]))
    assert [j.member_seeds[0] for j in longest[:20]] == list(range(20))  # one cell's seeds, then the next cell
    assert sorted(j.job_id for j in longest) == sorted(j.job_id for j in jobs)


def test_dry_run_prints_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["+experiment=cartpole_grid", "dry_run=true", "seeds_per_job=4"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "runs: 1200" in out
    assert any("4 seeds per job" in line and "300 jobs" in line for line in out)
    assert any(line.strip().startswith("cartpole.") for line in out)
    assert list(tmp_path.iterdir()) == []


BAD = [
    (["foo=1"], "foo"),
    (["ppo.nope=1"], "ppo.nope"),
    (["task=nope"], "task"),
    (["+experiment=nope"], "experiment"),
    (["grid.nets=[ann,lsg]"], "grid.nets"),
    (["snn.surrogate=triangle"], "snn.surrogate"),
    (["executor=dask"], "executor"),
    (["executor.name=dask"], "executor.name"),
    (["grid.topologies=[[64],[]]"], "grid.topologies"),
    (["grid.topologies=[[64,0]]"], "grid.topologies"),
    (["grid.topologies=[]"], "grid.topologies"),
    (["seeds=0"], "seeds"),
    (["seeds=abc"], "seeds"),
    (["max_attempts=0"], "max_attempts"),
    (["executor.timeout_min=-1"], "executor.timeout_min"),
    (["executor=slurm", "executor.timeout_min=0"], "executor.timeout_min"),
    (["device=tpu"], "device"),
    (["runner=nowhere:fn"], "runner"),
    (["grid.topologies=[[64]"], "grid.topologies"),
    # ranges, declared once next to each field (runners/spec.py, sweep/schema.py)
    (["ppo.learning_rate=-1"], "ppo.learning_rate"),
    (["ppo.learning_rate=0"], "ppo.learning_rate"),
    (["ppo.discount=2"], "ppo.discount"),
    (["ppo.gae_lambda=-0.1"], "ppo.gae_lambda"),
    (["ppo.chunk_samples=-5"], "ppo.chunk_samples"),
    (["ppo.envs=0"], "ppo.envs"),
    (["ppo.updates=0"], "ppo.updates"),
    (["ppo.ratio_clip=0"], "ppo.ratio_clip"),
    (["ppo.reward_scale=0"], "ppo.reward_scale"),
    (["ppo.write_interval=0"], "ppo.write_interval"),
    (["ppo.lr_min=0.1", "ppo.lr_max=0.01"], "ppo.lr_min"),
    (["snn.decay=1.5"], "snn.decay"),
    (["snn.decay=1"], "snn.decay"),
    (["snn.threshold=0"], "snn.threshold"),
    (["snn.width=-1"], "snn.width"),
    (["snn.ticks=0"], "snn.ticks"),
    (["executor.poll_seconds=-1"], "executor.poll_seconds"),
    (["executor.workers=-2"], "executor.workers"),
    (["seeds=100000000", "dry_run=true"], "seeds"),
    (["seeds_per_job=-1"], "seeds_per_job"),
    # constraints between fields, checked before anything runs
    (["ppo.bptt=3"], "ppo.bptt"),
    (["ppo.mini_batches=7"], "ppo.mini_batches"),
    (["ppo.checkpoint_interval=10"], "ppo.checkpoint_interval"),
    (["ppo.value_scaler_update=targets"], "ppo.value_scaler_update"),
    (["grid.order=random"], "grid.order"),
    (["runner=os:getcwd"], "runner"),
    (["runner=os"], "runner"),
    (["runner=os:sep"], "runner"),
    (["+task.options.foo=1"], "task.options.foo"),     # each task's options have a schema
    (["task=ant", "+task.options.max_force=1"], "task.options.max_force"),
    # named arms: a grid.nets entry that is a known net with settings of its own
    (["+arms.wide.net=lsg"], "arms.wide.net"),
    (["+arms.ann.net=snn"], "arms.ann"),
    (["+arms.x.net=snn", "+arms.x.settings.ppo.mini_batches=7"], "(in arm x)"),
    (["+arms.x.net=snn", "+arms.x.settings.task.foo=1"], "arms.x.settings.task"),
    (["+arms.x.net=snn", "+arms.x.settings.ppo.nope=1"], "arms.x.settings.ppo"),
    (["+arms.x.net=snn", "+arms.x.settings.ppo.envs=lots"], "arms.x.settings.ppo"),
    (["ppo.critic_learning_rate=1e-3"], "ppo.critic_learning_rate"),
    (["ppo.critic_learning_rate=-1"], "ppo.critic_learning_rate"),
    (["+arms.x.net=snn", "+arms.x.settings.ppo.envs=8", "grid.nets=[ann,x]", "-m", "ppo.envs=4,8"], "axes"),
    (["task=tracking", "grid.nets=[sg,w]", "+arms.w.net=sg", "+arms.w.settings.ppo.envs=8"], "arms.w.settings.ppo"),
    (["task=ant_v4", "grid.nets=[popsan]", "popsan.critic=[0]"], "popsan.critic"),
    (["task=tracking", "grid.nets=[sg]", "task.options.learning_rate=0"], "task.options.learning_rate"),
    (["name=${oops}"], "name: Interpolation key 'oops' not found"),   # resolved before validation, still one line
    (["task.options.obs_clip=1"], "needs a leading +: +task.options.obs_clip=1"),
] + ([(["executor=slurm"], "executor.cluster")] if shutil.which("sbatch") is None else [])  # no Slurm here


@pytest.mark.parametrize("overrides,key", BAD, ids=[" ".join(o) for o, _ in BAD])
def test_bad_config_exits_2_naming_the_key(overrides, key, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["+experiment=smoke", f"results_dir={tmp_path}/sweep", *overrides]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err, err
    assert list(tmp_path.iterdir()) == []  # no sweep folder, no outputs/


def test_python_dash_m_sweep_exit_codes(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    bad = subprocess.run([sys.executable, "-m", "sweep", "+experiment=smoke", "seeds=0",
                          f"results_dir={tmp_path}/s"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert bad.returncode == 2 and "seeds" in bad.stderr and not (tmp_path / "s").exists()
    dry = subprocess.run([sys.executable, "-m", "sweep", "+experiment=ant_grid", "dry_run=true"],
                         cwd=tmp_path, env=env, capture_output=True, text=True)
    assert dry.returncode == 0 and "runs: 1200" in dry.stdout.splitlines()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("text, expected", [
    ("", ["experiment:", "zz.yaml", "# @package _global_"]),                        # empty file
    ("# @package _global_\ngrid:\n  nets: [ann, snn\n", ["zz.yaml:4:", "flow sequence"]),  # YAML syntax
    ("# @package _global_\nfoo: 1\n", ["foo:", "zz.yaml"]),                         # unknown key
])
def test_a_broken_experiment_file_names_the_file_and_the_problem(text, expected, tmp_path, capsys, monkeypatch):
    import sweep.schema as schema

    conf = tmp_path / "conf"
    shutil.copytree(CONF_DIR, conf)
    (conf / "experiment" / "zz.yaml").write_text(text)
    monkeypatch.setattr(schema, "CONF_DIR", conf)
    monkeypatch.chdir(tmp_path)
    assert main(["+experiment=zz", "dry_run=true"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(e in err[0] for e in expected), err


def test_runner_module_code_runs_only_when_jobs_run(tmp_path, capsys, monkeypatch):
    """runner= is code execution (like Hydra's _target_): --cfg and dry_run check
    that the module exists without importing it."""
    (tmp_path / "noisy_runner_mod.py").write_text(
        "import pathlib\npathlib.Path(__file__).with_name('ran').write_text('x')\n"
        "def run(spec, on_update=None):\n    return []\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    for extra in (["dry_run=true"], ["--cfg"]):
        assert main(["+experiment=smoke", "runner=noisy_runner_mod:run", *extra]) == 0
        assert not (tmp_path / "ran").exists()
    assert main(["+experiment=smoke", "runner=no_such_module_here:run", "dry_run=true"]) == 2
    assert "runner: cannot find module" in capsys.readouterr().err


def test_help_lists_every_experiment_and_group_option(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in EXPERIMENTS:
        assert f"  {name} " in out
    assert "executor   local, ray, slurm" in out and "task       ant, ant_v4, cartpole, tracking" in out


@pytest.mark.parametrize("argv, says", [
    ([], "no experiment given"),
    (["--info"], "--info: not supported"),
    (["+experiment=smoke", "-m", "grid.nets=ann,snn"], "-m grid.nets: not a grid axis"),
    (["+experiment=smoke", "-m", "snn.decay=0.2,1.5"], "snn.decay: 1.5; allowed: within [0, 1)"),
    (["+experiment=smoke", "-m", "snn.surrogate=sigmoid,triangle"], "snn.surrogate"),
    (["+experiment=smoke", "-m", "snn.surrogate=choice(sigmoid,triangle)"], "snn.surrogate"),
    (["+experiment=smoke", "-m", "snn.decay=interval(0,1)"], "not a list of values; allowed: A,B, choice(A,B)"),
    (["+experiment=smoke", "-m", "snn.decay=shuffle(0.1,0.2)"], "shuffle() orders the axis anew"),
    (["--shell-completion"], "not supported"),
    (["+experiment=smoke", "--cfg", "hydra"], "--cfg hydra: not supported"),
    (["+experiment=smoke", "hydra.run.dir=/tmp/x"], "hydra.run.dir: not used"),
    (["+experiment=smoke", "hydra.job.chdir=true"], "hydra.job.chdir: not used"),
    (["+experiment=smoke", "--frobnicate"], "--frobnicate: unknown flag"),
    (["grid.nets=ann,snn"], "grid.nets='[ann,snn]'"),
    (["experiment=smoke"], "+experiment=NAME"),
    (["+experiment=smoke", "snn.surrogate=rectangular,sigmoid"], "or an extra grid axis, -m first: -m snn.surrogate="),
    (["+experiment=smoke", "seeds=1,2"], "seeds: 1,2 is several values; allowed: one value"),
    (["+experiment=smoke", "snn.decay=interval(0,1)"], "snn.decay: interval(0,1) is a sweep; allowed: one value"),
    (["+experiment=smoke", "task=glob(*)"], "task: glob(*) is a sweep; allowed: one task per sweep"),
    (["+experiment=smoke", "~task"], "task: '~task' removes the task, and a sweep trains one; allowed: ant, "),
])
def test_hydra_flags_work_or_are_one_line_with_the_alternative(argv, says, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("sweep:")]
    assert len(err) == 1 and says in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("axis, shown", [
    ("snn.surrogate=choice(rectangular,sigmoid)", "snn.surrogate in [rectangular, sigmoid]"),
    ("ppo.bptt=range(1,3)", "ppo.bptt in [1, 2]"),
    ("snn.decay=0.1,0.2", "snn.decay in [0.1, 0.2]"),
    ("snn.decay=sort(0.3,0.1)", "snn.decay in [0.1, 0.3]"),
])
def test_a_grid_axis_takes_hydras_sweep_grammar(axis, shown, tmp_path, capsys, monkeypatch):
    """-m KEY=... is parsed by Hydra's override parser: the plan shows the axis's values."""
    monkeypatch.chdir(tmp_path)
    assert main(["+experiment=smoke", "-m", axis, "dry_run=true"]) == 0
    assert f"axes: {shown} -> 2 variants" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []


def test_cfg_job_prints_the_composed_config_or_one_package(capsys):
    assert main(["+experiment=smoke", "--cfg", "job", "--resolve"]) == 0
    assert "name: smoke" in capsys.readouterr().out
    assert main(["+experiment=smoke", "--cfg", "job", "--package", "ppo.envs"]) == 0
    assert capsys.readouterr().out.strip() == "16"
    # Hydra's own flag parser: its short forms, flags after the overrides, a package's header
    assert main(["-c", "+experiment=smoke", "-p", "ppo", "ppo.envs=32"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "# @package ppo" and "envs: 32" in out
    assert main(["+experiment=smoke", "--cfg", "job", "--package"]) == 2
    assert capsys.readouterr().err.strip() == "sweep: argument --package/-p: expected one argument"


def test_an_arm_is_a_net_with_settings_of_its_own_in_ids_spec_and_identity():
    """grid.nets may name an arm: its runs carry the arm's name, its jobs train the arm's net with
    its settings merged over the sweep's, and its settings are part of the sweep's identity (a
    sweep without arms keeps the identity it always had, so older ledgers resume)."""
    from sweep.plan import expand, job_spec, settings

    plain = load(["+experiment=smoke"])
    cfg = load(["+experiment=smoke", "grid.nets=[ann,snn,snn_slow]", "+arms.snn_slow.net=snn",
                "+arms.snn_slow.settings.ppo.learning_rate=1e-5", "+arms.snn_slow.settings.snn.ticks=2"])
    assert "arms" not in settings(plain) and settings(plain) == settings(load(["+experiment=smoke", "grid.nets=[ann,snn]"]))
    jobs = [j for j in expand(cfg) if j.net == "snn_slow"]
    assert jobs and all(".snn_slow." in j.job_id for j in jobs)
    spec = jobs[0].spec
    assert spec["net"] == "snn" and spec["ppo"]["learning_rate"] == 1e-5 and spec["snn"]["ticks"] == 2
    base = job_spec(cfg, "snn", jobs[0].topology, jobs[0].member_seeds)
    assert {k: v for k, v in spec["ppo"].items() if k != "learning_rate"} == \
        {k: v for k, v in base["ppo"].items() if k != "learning_rate"}
    assert base["ppo"]["learning_rate"] == plain.ppo.learning_rate  # the plain net is untouched
    ident = settings(cfg)
    assert ident["arms"]["snn_slow"]["ppo"]["learning_rate"] == 1e-5
    other = load(["+experiment=smoke", "grid.nets=[ann,snn,snn_slow]", "+arms.snn_slow.net=snn",
                  "+arms.snn_slow.settings.ppo.learning_rate=2e-5", "+arms.snn_slow.settings.snn.ticks=2"])
    assert settings(other) != ident


def test_a_ledger_written_before_new_settings_existed_still_resumes(tmp_path, capsys):
    """Fields added since a sweep began (with the default that keeps the old behaviour) do not make
    its folder 'another sweep'; setting one to another value does. The committed Cartpole grid was
    written by the code at tag repro-cartpole-1, before ppo.shuffle, ppo.critic_learning_rate, ...
    existed: today's code must resume it."""
    import shutil as sh

    from sweep.plan import settings, settings_diff

    new = settings(load(["+experiment=smoke"]))
    old = json.loads(json.dumps(new))
    for key in ("shuffle", "critic_learning_rate", "state_scaler", "value_scaler"):
        del old["ppo"][key]
    del old["popsan"]["log_std_init"]
    assert settings_diff(old, new) is None
    changed = settings(load(["+experiment=smoke", "ppo.shuffle=true"]))
    assert settings_diff(old, changed) == 'ppo.shuffle: "<absent>" -> true'
    ledger = ROOT / "results" / "cartpole_grid" / "ledger.sqlite"
    if not ledger.exists():
        pytest.skip("no committed Cartpole grid in this checkout")
    (tmp_path / "cg").mkdir()
    sh.copy(ledger, tmp_path / "cg" / "ledger.sqlite")
    assert main(["+experiment=cartpole_grid", f"results_dir={tmp_path / 'cg'}", "dry_run=true"]) == 0, \
        capsys.readouterr().err
    assert "runs already finished" in capsys.readouterr().out


def test_each_task_trains_the_nets_its_registry_entry_declares():
    """The task YAMLs name no nets: composing takes the registry's, the one list."""
    from runners.tasks import REGISTRY

    for name in ("cartpole", "ant", "ant_v4", "tracking"):
        assert "nets" not in (CONF_DIR / "task" / f"{name}.yaml").read_text()
        grid = [f"grid.nets=[{REGISTRY[name].nets[0]}]"]
        assert load([f"task={name}", *grid]).task.nets == list(REGISTRY[name].nets)


@pytest.mark.parametrize("key, values", [
    ("snn.decay", ["0.1", "0.5"]),
    ("snn.surrogate", ["sigmoid", "gaussian", "rectangular"]),
    ("ppo.updates", ["2", "3"]),
    ("ppo.compile", ["true", "false"]),
    ("ppo.learning_rate", ["1e-4", "3.0e-3"]),
])
def test_axis_values_composed_once_equal_a_full_load_of_each(key, values):
    """load_each composes the sweep once and sets each value on a copy: the
    configs are the ones a plain override of that value gives."""
    from sweep.compose import load, load_each

    base = ["+experiment=smoke", "seeds=2"]
    assert load_each(base, key, values) == [load([*base, f"{key}={v}"]) for v in values]
