"""Bad input and faults in a results folder, entry point by entry point: each
gets one line naming the key (or file) and what is allowed, exit code 2, and
nothing written. The tables below are the cases (docs/bad-inputs.md lists
them with the rest of what the project is tested against). Real entry
functions (``runners.__main__.main``, ``sweep.__main__.main``,
``analysis.__main__.main``), real ledgers and checkpoints, a real second
process holding an SQLite lock."""
from __future__ import annotations

import contextlib
import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from analysis.__main__ import main as analysis_main
from runners.__main__ import main as runners_main
from sweep.__main__ import main as sweep_main

ROOT = Path(__file__).resolve().parents[1]
TINY_RUN = ["task=cartpole", "net=ann", "topology=[4]", "ppo.envs=4", "ppo.rollouts=4", "ppo.updates=1",
            "ppo.eval_envs=2", "ppo.checkpoint_interval=0"]
SMOKE = ["+experiment=smoke", "runner=tests.sweep_runners:fake", "report=false", "progress=false",
         "executor.workers=1"]


def one_line(capsys, starts: str) -> str:
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(starts), err
    return lines[0]


def runners_exit(argv) -> int:
    try:
        return runners_main(argv)
    except SystemExit as e:
        return e.code


# ---------------------------------------------------------------- python -m runners

RUNNERS_ARGS = [  # argument -> what the one line says
    ("topology=[0]", "topology: [0]; allowed: a non-empty list of hidden widths >= 1"),
    ("member_seeds=[]", "member_seeds: []; allowed: one seed or more"),
    ("member_seeds=[1,1]", "member_seeds: [1, 1] has seed 1 twice; allowed: distinct seeds"),
    ("member_seeds=[-1]", "member_seeds: -1; allowed: seeds within [0, 9999]"),
    ("member_seeds=[10000]", "member_seeds: 10000; allowed: seeds within [0, 9999]"),
    ("net=foo", "net: 'foo'; allowed for task cartpole: ann, snn, popsan"),
    ("envs=abc", "unknown key 'envs'"),
    ("ppo.envs=abc", "ppo.envs: 'abc'; allowed: an integer"),
    ("ppo.envs=10000000000000000000000", "ppo.envs: 10000000000000000000000; allowed: within [1, 16777216]"),
    ("ppo.updates=2.5", "ppo.updates: 2.5; allowed: an integer"),
    ("device=foo", "device: 'foo'; allowed: cpu, cuda, cuda:N"),
    ("task_options.obs_clip=abc", "task_options.obs_clip: 'abc'; allowed: a number"),
    ("task_options.dt=0", "task_options.dt: 0; allowed: within (0, 1]"),
    ("task_options.substeps=0", "task_options.substeps: 0; allowed: within [1, 1000]"),
    ("task_options.cart_mass=-1", "task_options.cart_mass: -1; allowed: > 0"),
    ("task_options.gravty=9", "task_options.gravty: unknown option of task cartpole"),
    ("popsan.ticks=0", "popsan.ticks: 0; allowed: within [1, 1000]"),
    ("popsan.encoder_threshold=2", "popsan.encoder_threshold: 2; allowed: within (0, 1]"),
    ("snn.surrogate=tanh", "snn.surrogate: 'tanh'; allowed: rectangular"),
    ("ppo.bptt=3", "ppo.bptt: 3; allowed: a divisor of ppo.rollouts=4"),
    ("ppo.critic_learning_rate=0.001", "ppo.critic_learning_rate: 0.001 for net ann"),
    ("threads=-1", "threads: -1; allowed: within [0, 4096]"),
]


@pytest.mark.parametrize("arg, says", RUNNERS_ARGS, ids=[a for a, _ in RUNNERS_ARGS])
def test_runners_command_line_refuses_before_training(tmp_path, capsys, monkeypatch, arg, says):
    monkeypatch.chdir(tmp_path)
    assert runners_exit([*TINY_RUN, arg]) == 2
    assert says in one_line(capsys, "error: ")
    assert list(tmp_path.iterdir()) == []


def test_runners_refuses_what_only_this_machine_cannot_do(tmp_path, capsys):
    """A checkpoint into a folder that does not exist is found before training,
    not after it; CUDA and MuJoCo Warp on a machine without CUDA."""
    assert runners_exit([*TINY_RUN, f"checkpoint={tmp_path / 'no' / 'p.pt'}"]) == 2
    assert "allowed: a path in an existing folder" in one_line(capsys, "error: checkpoint: ")
    assert not (tmp_path / "no").exists()
    assert runners_exit([*TINY_RUN, "task=ant", "task_options.backend=warp"]) == 2
    assert "allowed: warp with device=cuda" in one_line(capsys, "error: task_options.backend: 'warp'")
    if not torch.cuda.is_available():
        assert runners_exit([*TINY_RUN, "device=cuda"]) == 2
        assert "no CUDA device is visible here" in one_line(capsys, "error: device: 'cuda'")


def test_fused_layer_without_a_compiler_is_refused_before_training(tmp_path, capsys, monkeypatch):
    """ppo.fused_layer builds its kernel with the C compiler on first use: with
    none found ($CC naming a missing one) the run is refused up front, naming
    the setting, and nothing is written."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert runners_exit([*TINY_RUN, "ppo.fused_layer=true"]) == 2
    assert "no C compiler" in one_line(capsys, "error: ppo.fused_layer: true; allowed: false on this machine")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def policy(tmp_path_factory) -> Path:
    """A real policy checkpoint of a one-update Cartpole run."""
    path = tmp_path_factory.mktemp("policy") / "p.pt"
    assert runners_exit([*TINY_RUN, f"checkpoint={path}"]) == 0
    return path


def test_runners_evaluate_refuses_checkpoints_it_cannot_use(tmp_path, capsys, policy):
    saved = torch.load(policy, weights_only=True)
    raw = policy.read_bytes()
    cases = {  # file name -> (what it holds, what the one line says)
        "truncated.pt": (raw[: len(raw) // 2], "not a readable checkpoint"),
        "empty.pt": (b"", "not a readable checkpoint"),
        "cuda.pt": ({**saved, "spec": {**saved["spec"], "device": "cuda"}}, "evaluate it with device=cpu"),
        "other_task.pt": ({**saved, "spec": {**saved["spec"], "task": "tracking", "net": "sg"}},
                          "a checkpoint of task 'tracking'; allowed: a policy of an RL task"),
        "mismatch.pt": ({**saved, "spec": {**saved["spec"], "task": "ant"}}, "its weights do not fit"),
        "bad_spec.pt": ({**saved, "spec": {**saved["spec"], "ppo": {**saved["spec"]["ppo"], "envs": "x"}}},
                        "its spec cannot run here (ppo.envs: 'x'; allowed: an integer)"),
        "no_spec.pt": ({"model": saved["model"]}, "not a policy checkpoint"),
    }
    for name, (content, says) in cases.items():
        if name == "cuda.pt" and torch.cuda.is_available():
            continue
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            torch.save(content, path)
        assert runners_exit(["evaluate", f"checkpoint={path}"]) == 2, name
        assert says in one_line(capsys, f"error: {path}"), name
    (tmp_path / "folder.pt").mkdir()
    assert runners_exit(["evaluate", f"checkpoint={tmp_path / 'folder.pt'}"]) == 2
    one_line(capsys, "error: ")
    assert runners_exit(["evaluate", f"checkpoint={tmp_path / 'cuda.pt'}", "device=cpu"]) == 0
    assert json.loads(capsys.readouterr().out)["eval_return"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*cases, "folder.pt"])  # nothing written


# ---------------------------------------------------------------- python -m sweep: values

SWEEP_OVERRIDES = [  # override -> the key the one line starts with (after "sweep: ")
    ("+task.options.obs_clip=abc", "task.options.obs_clip: 'abc'; allowed: a number"),
    ("+task.options.dt=0", "task.options.dt: 0; allowed: within (0, 1]"),
    ("+task.options.substeps=0", "task.options.substeps: 0"),
    ("+task.options.cart_mass=-1", "task.options.cart_mass: -1; allowed: > 0"),
    ("ppo.envs=10000000000000000000000", "ppo.envs: 10000000000000000000000; allowed: within [1, 16777216]"),
    ("popsan.ticks=0", "popsan.ticks: 0"),
    ("popsan.std=0", "popsan.std: 0"),
    ("seeds=1001", "seeds: 1001; allowed: within [1, 1000]"),
]


def test_sweep_validation_runs_the_runners_check_on_every_cell(tmp_path, capsys):
    """The sweep's dry run refuses what a job would refuse (the same check,
    runners/validation.py), named as the sweep names it; nothing is created."""
    base = ["+experiment=smoke", "dry_run=true", f"results_dir={tmp_path / 'sweep'}"]
    for override, says in SWEEP_OVERRIDES:
        assert sweep_main([*base, override]) == 2, override
        assert says in one_line(capsys, "sweep: "), override
    assert sweep_main([*base, "task=ant", "grid.nets=[ann]", "+task.options.backend=warp"]) == 2
    one_line(capsys, "sweep: task.options.backend: 'warp' with device cpu")
    assert sweep_main([*base, "task=tracking", "grid.nets=[lsg]", "snn.surrogate=sigmoid"]) == 2
    one_line(capsys, "sweep: snn.surrogate: 'sigmoid' for net lsg")
    assert not (tmp_path / "sweep").exists()


# ---------------------------------------------------------------- the ledger of a sweep folder

@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> Path:
    """A finished smoke sweep (the stand-in runner): its folder, kept clean."""
    folder = tmp_path_factory.mktemp("finished") / "sweep"
    assert sweep_main([*SMOKE, f"results_dir={folder}"]) == 0
    return folder


def copy_of(finished_sweep: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "sweep"
    shutil.copytree(finished_sweep, folder)
    return folder


def set_meta(folder: Path, key: str, text: str | None) -> None:
    con = sqlite3.connect(folder / "ledger.sqlite")
    if text is None:
        con.execute("DELETE FROM meta WHERE key = ?", (key,))
    else:
        con.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, text))
    con.commit()
    con.close()


LEDGER_FAULTS = [  # (meta key, new JSON text or None to delete it, what the one line says)
    ("settings", None, "does not record the settings its runs were made with"),
    ("settings", '"ppo"', "its meta settings is 'ppo', not what sweep writes (a dict)"),
    ("invocations", '"many"', "its meta invocations is 'many'"),
    ("name", "{not json", "its meta key 'name' is not JSON"),
    ("schema_version", "99", "was written by a newer version of sweep (ledger schema 99"),
    ("name", '"another"', "holds sweep 'another', not 'smoke'; resume it with name=another"),
]


def test_a_ledger_that_is_not_what_this_version_wrote_is_refused(tmp_path, capsys, finished_sweep):
    """Each fault in a copy of a finished sweep's ledger: the rerun refuses it in
    one line and leaves the ledger as it was (no invocation recorded)."""
    for i, (key, text, says) in enumerate(LEDGER_FAULTS):
        folder = copy_of(finished_sweep, tmp_path / str(i))
        set_meta(folder, key, text)
        before = (folder / "ledger.sqlite").read_bytes()
        assert sweep_main([*SMOKE, f"results_dir={folder}"]) == 2, key
        assert says in one_line(capsys, "sweep: results_dir: "), key
        assert (folder / "ledger.sqlite").read_bytes() == before


def test_a_ledger_locked_by_another_process_is_one_line(tmp_path, capsys, finished_sweep):
    """Another process holds a write transaction on the ledger (an sqlite3
    shell left in BEGIN EXCLUSIVE): the sweep says so instead of waiting a
    minute and printing a traceback; once it is released the sweep resumes."""
    folder = copy_of(finished_sweep, tmp_path)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sqlite3, sys; con = sqlite3.connect(sys.argv[1]); "
         "con.execute('BEGIN EXCLUSIVE'); print('held', flush=True); sys.stdin.read()",
         str(folder / "ledger.sqlite")], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert sweep_main([*SMOKE, f"results_dir={folder}"]) == 2
        assert "is locked by another process" in one_line(capsys, "sweep: results_dir: ")
    finally:
        holder.stdin.close()
        holder.wait(timeout=120)
    assert sweep_main([*SMOKE, f"results_dir={folder}"]) == 0


@contextlib.contextmanager
def read_only(folder: Path):
    """``folder`` made immutable (chattr +i: read-only even for root, as a
    read-only mount is); skips the test where that is not possible."""
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(folder)],
                                                        capture_output=True).returncode:
        pytest.skip("chattr +i is not available here")
    try:
        yield folder
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)


def test_a_read_only_folder_is_not_told_to_move_a_fine_ledger_away(tmp_path, capsys, finished_sweep):
    folder = copy_of(finished_sweep, tmp_path)
    with read_only(folder):
        assert sweep_main([*SMOKE, f"results_dir={folder}"]) == 2
        line = one_line(capsys, "sweep: results_dir: ")
        assert "not writable" in line and "move it away" not in line
        # the report cannot go there either: one line, before anything is read or written
        assert analysis_main([str(folder)]) == 2
        assert "is not writable" in one_line(capsys, "python -m analysis: ")
        assert analysis_main([str(folder), "--out", str(tmp_path / "elsewhere")]) == 0
    assert (tmp_path / "elsewhere" / "report.html").is_file()


# ---------------------------------------------------------------- python -m analysis

def test_analysis_refuses_in_one_line_before_writing(tmp_path, capsys, finished_sweep):
    folder = copy_of(finished_sweep, tmp_path)
    junk = tmp_path / "junk.sqlite"
    junk.write_text("not a database")
    assert analysis_main([str(junk)]) == 2
    assert "is not a readable sweep ledger" in one_line(capsys, f"python -m analysis: {junk}")
    other = tmp_path / "other.sqlite"
    with contextlib.closing(sqlite3.connect(other)) as con:
        con.execute("CREATE TABLE t (x)")
    assert analysis_main([str(other)]) == 2
    one_line(capsys, f"python -m analysis: {other} is an SQLite file of something else")
    assert analysis_main(["export", str(junk)]) == 2
    one_line(capsys, "python -m analysis export: ")

    out_file = tmp_path / "out.txt"
    out_file.write_text("mine")
    assert analysis_main([str(folder), "--out", str(out_file)]) == 2
    one_line(capsys, f"python -m analysis: --out: {out_file} is a file")
    assert analysis_main([str(folder), "--out", str(out_file / "report")]) == 2
    one_line(capsys, f"python -m analysis: --out: {out_file} is a file")
    assert out_file.read_text() == "mine"

    newer = copy_of(finished_sweep, tmp_path / "newer")
    set_meta(newer, "schema_version", "99")
    assert analysis_main([str(newer)]) == 2
    assert "newer version of sweep (ledger schema 99" in one_line(capsys, "python -m analysis: ")
    assert not (newer / "report.html").exists()

    (folder / "runs.csv").mkdir()
    assert analysis_main(["export", str(folder)]) == 2
    one_line(capsys, f"python -m analysis export: {folder / 'runs.csv'} is a folder")
    assert not (folder / "curves.csv").exists()

    (folder / "report.md").write_text("# My notes on this sweep\n")
    assert analysis_main([str(folder)]) == 2
    one_line(capsys, f"python -m analysis: {folder / 'report.md'} exists and is not a report this tool wrote")
    assert (folder / "report.md").read_text() == "# My notes on this sweep\n"
    assert not (folder / "report.html").exists()


def test_a_report_rewrites_its_own_files(tmp_path, capsys, finished_sweep):
    """What refuse_others protects is someone else's file: a report's own
    report.md is rewritten by the next report, as before."""
    folder = copy_of(finished_sweep, tmp_path)
    assert analysis_main([str(folder)]) == 0
    first = (folder / "report.md").read_text()
    assert analysis_main([str(folder)]) == 0
    assert (folder / "report.md").read_text() == first


def test_snapshot_refused_creates_no_folder(tmp_path, capsys):
    from sweep.snapshot import main as snapshot_main

    junk = tmp_path / "junk.sqlite"
    junk.write_text("not a database")
    assert snapshot_main([str(junk), str(tmp_path / "new" / "dst")]) == 2
    one_line(capsys, "snapshot: ")
    assert not (tmp_path / "new").exists()
