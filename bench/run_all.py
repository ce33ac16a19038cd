"""Run every benchmark in bench/ and write BENCHMARKS.md from what they print.

Each ``bench/bench_*.py`` that exists runs as its own subprocess (with
OMP_WAIT_POLICY=PASSIVE and a timeout; on a timeout its whole process group is
ended and what it printed so far is kept). The scripts print Markdown tables
and ratio lines against a peer measured in the same run; this collects their
stdout verbatim, one section per script, under a header with the machine, the
versions, the date and the load, and a summary of every ratio line.

``--quick`` runs each script with the reduced options in :data:`QUICK` (the
report says so and lists them); without it each runs with its defaults or the
options in :data:`FULL`, about an hour on this 2-core machine.

    python bench/run_all.py [--quick] [--only bench_skrl.py ...] [--timeout S] [--out BENCHMARKS.md]
    python bench/run_all.py --render    # rewrite BENCHMARKS.md from the last run's saved output
    python bench/run_all.py --only bench_roofline.py --splice [--quick]   # replace one section in place

``--only`` reruns the named scripts and keeps the other sections of the last
run of the same mode; a kept section says when and at which commit it ran. With
``--splice`` the other sections are kept from --out itself instead (a
checkout without the saved output of the last run), each spliced section
saying when and at which commit it ran.

The raw output of the last run is kept in results/benchmarks/run_all.json
(ignored by git), so the report can be re-rendered without rerunning.
"""
from __future__ import annotations

import argparse
import ast
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
sys.path.insert(0, str(ROOT))

from sweep import provenance  # noqa: E402

# Reduced options per script for --quick: each keeps its peer comparison and
# finishes in minutes on 2 shared cores. Scripts not listed run with defaults.
QUICK: dict[str, list[str]] = {
    "bench_cartpole_learning.py": ["--seeds", "2", "--skip-timing"],
    "bench_seed_stacking.py": ["--seeds", "4", "--updates", "3"],
    "bench_scheduler.py": [],
    "bench_ant_env.py": ["--envs", "512", "--steps", "5", "--repeats", "1"],
    "bench_ant_learning.py": ["--envs", "64", "--eval-envs", "8", "--updates", "2"],
    "bench_ant_cells.py": ["--updates", "1", "--threads", "1", "--cells", "ann:256", "snn:256"],
    "bench_numerics.py": ["--updates", "2", "--rounds", "1"],
    "bench_tracking.py": ["--members", "4", "--samples", "100", "--skip-grid"],
    "bench_skrl.py": ["--seeds", "5", "--compile", "--fused"],  # minutes; 5 seeds give the timing, not the returns
    "bench_grid_cost.py": ["--quick"],
    "bench_roofline.py": ["--quick", "--updates", "3"],
    "bench_coschedule.py": ["--quick", "--updates", "1"],
    "bench_fused_kernel.py": ["--reps", "9", "--against", "f984918"],  # before the row-order SNN layer and heads backward, the hidden ELU
    "bench_update_ops.py": ["--peer", "b76ca24", "--updates", "2"],
    "bench_ant_blowups.py": ["--envs", "64", "--steps", "500"],
    "bench_compiled_step.py": ["--reps", "3"],
}
# Options of a full run where a script's defaults are not what the report wants.
FULL: dict[str, list[str]] = {
    "bench_skrl.py": ["--compile", "--fused"],
    # Every update costs the same (fixed batch), so 10 timed updates per run
    # extrapolate the 100-update budget; the evaluation runs in full.
    "bench_grid_cost.py": ["--updates", "10"],
    # The peer is the scheduler before the driver's split (the old sweep/driver.py), in the same run.
    "bench_scheduler.py": ["--peer", "d3e11a7"],
    # The peer is the PPO update before its op-count reductions (the same bits: tests/test_update_ops.py).
    "bench_update_ops.py": ["--peer", "b76ca24"],
    # The peer is the fused layer's kernel before its row groups and register-held head sums (the same bits).
    "bench_fused_kernel.py": ["--against", "f984918"],
}
ORDER = list(QUICK)  # scripts run in this order, then any others by name
TIMEOUT_QUICK, TIMEOUT_FULL = 900, 6 * 3600
RAW = ROOT / "results" / "benchmarks" / "run_all.json"
PACKAGES = ("torch", "numpy", "gymnasium", "mujoco", "mujoco-warp", "skrl", "snntorch", "hydra-core", "optuna")


def scripts(only: list[str]) -> list[Path]:
    found = {p.name: p for p in BENCH.glob("bench_*.py")}
    names = [n for n in ORDER if n in found] + sorted(n for n in found if n not in ORDER)
    if only:
        unknown = sorted(set(only) - set(found))
        if unknown:
            raise SystemExit(f"no such benchmark: {', '.join(unknown)}; found: {', '.join(sorted(found))}")
        names = [n for n in names if n in only]
    return [found[n] for n in names]


def title(path: Path) -> str:
    """The first paragraph of the script's docstring, on one line."""
    doc = (ast.get_docstring(ast.parse(path.read_text())) or "").strip()
    return " ".join(doc.split("\n\n")[0].split()) if doc else path.stem


def versions() -> str:
    """The versions line of the report: python and the installed packages that matter here."""
    return ", ".join(f"{name} {v}" for name, v in provenance.versions(PACKAGES).items())


def commit() -> str:
    sha, dirty = provenance.commit()
    return "unknown" if sha is None else sha[:7] + (" (with uncommitted changes)" if dirty else "")


def run(path: Path, args: list[str], timeout: float) -> dict:
    """Run one benchmark; returns its stdout, stderr, exit code, wall seconds and loads."""
    env = {**os.environ, "OMP_WAIT_POLICY": "PASSIVE", "PYTHONPATH": str(ROOT),
           "PYTHONUNBUFFERED": "1"}
    load0, t0 = os.getloadavg()[0], time.perf_counter()
    proc = subprocess.Popen([sys.executable, str(path), *args], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
        rc, status = proc.returncode, "ok" if proc.returncode == 0 else f"failed (exit {proc.returncode})"
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the script and any workers it started
        out, err = proc.communicate()
        rc, status = None, f"timed out after {timeout:.0f} s (output so far kept)"
    return {"stdout": out, "stderr": err, "rc": rc, "status": status, "wall": time.perf_counter() - t0,
            "load": (load0, os.getloadavg()[0])}


RATIO = re.compile(r"ratio|speed-?up|\d(\.\d+)?x\b|\S / \S.*\d%", re.IGNORECASE)
HEADING = re.compile(r"^(#{1,4}) (.*)$")


def ratio_lines(stdout: str) -> list[str]:
    """The lines outside tables that state a ratio against a peer."""
    return [" ".join(line.split()) for line in stdout.splitlines()
            if line.strip() and not line.lstrip().startswith("|") and RATIO.search(line)]


def as_markdown(stdout: str) -> str:
    """Tables as they are; every other run of lines in a text block."""
    blocks, text = [], []

    def flush():
        if text:
            blocks.append("```text\n" + "\n".join(text) + "\n```")
            text.clear()

    table: list[str] = []
    for line in stdout.rstrip().splitlines():
        if line.lstrip().startswith("|"):
            flush()
            table.append(line.strip())
            continue
        if table:
            blocks.append("\n".join(table))
            table = []
        heading = HEADING.match(line.strip())
        if heading:  # a script's own heading, nested under its section
            flush()
            blocks.append(f"###{heading.group(1)[1:]} {heading.group(2)}")
        elif line.strip():
            text.append(line.rstrip())
        else:
            flush()
    flush()
    if table:
        blocks.append("\n".join(table))
    return "\n\n".join(blocks)


def report(results: list[tuple[Path, list[str], dict]], quick: bool, started: str, machine: str,
           header: dict[str, str]) -> str:
    mode = ("quick: each script with the reduced options shown (figures from short runs; ratios are "
            "the meaningful part)" if quick else "full: each script with its default options, except those shown")
    lines = [
        "# Benchmarks",
        "",
        f"Written by `python bench/run_all.py{' --quick' if quick else ''}` from "
        + ("real runs (a section kept from an earlier run says when and at which commit it ran)"
           if any(r.get("date", started) != started for _, _, r in results) else "one real run")
        + "; do not edit by hand, rerun it. Every script measures a peer in the same run and prints the ratio: timings on the "
        "shared 2-core machine are only comparable within one script's run, so read the ratios, and the "
        "load beside them.",
        "",
        f"- date: {started}",
        f"- machine: {machine}",
        f"- versions: {header['versions']}",
        f"- commit: {header['commit']}",
        f"- mode: {mode}",
        "",
        "## Summary",
        "",
        "| benchmark | options | status | wall s | load(1m) before -> after | ratios against the peer in the same run |",
        "|---|---|---|---|---|---|",
    ]
    for path, args, r in results:
        ratios = "<br>".join(ratio_lines(r["stdout"])) or "see its tables"
        lines.append(f"| [{path.name}](#{path.stem}) | `{' '.join(args) or '(defaults)'}` | "
                     f"{r['status']} | {r['wall']:.0f} | {r['load'][0]:.2f} -> {r['load'][1]:.2f} | "
                     f"{ratios.replace('|', '/')} |")
    for path, args, r in results:
        when = (f", run {r['date']} at commit {r['commit']}"
                if (r.get("date"), r.get("commit")) not in ((started, header["commit"]), (None, None)) else "")
        lines += ["", f"## {path.stem}", "", f"{title(path)}", "",
                  f"`{' '.join(['python', 'bench/' + path.name, *args])}`"
                  f" — {r['status']}, {r['wall']:.0f} s, load(1m) {r['load'][0]:.2f} -> {r['load'][1]:.2f}{when}", ""]
        lines.append(as_markdown(r["stdout"]) or "_(printed nothing)_")
        if r["rc"] != 0:
            tail = "\n".join(r["stderr"].rstrip().splitlines()[-20:])
            lines += ["", "<details><summary>stderr (last 20 lines)</summary>", "", "```text", tail, "```",
                      "", "</details>"]
    return "\n".join(lines) + "\n"


def sections(text: str) -> tuple[dict[str, str], dict[str, str]]:
    """A report's summary rows and its sections, each by script name."""
    rows = {m.group(1): line for line in text.splitlines()
            if (m := re.match(r"\| \[(bench_\w+\.py)\]", line))}
    parts = re.split(r"(?m)^(?=## )", text)
    secs = {m.group(1) + ".py": part for part in parts if (m := re.match(r"## (bench_\w+)\n", part))}
    return rows, secs


def splice(existing: str, results: list[tuple[Path, list[str], dict]], quick: bool, machine: str,
           header: dict[str, str]) -> str:
    """``existing`` (a report) with the summary row and section of each result
    replaced, or added where the report has none; every other section stays
    as it was. Each spliced section says when and at which commit it ran."""
    # An empty "started" makes report() note each section's own date and commit.
    rows, secs = sections(report(results, quick, "", machine, header))
    old_rows, old_secs = sections(existing)
    out = existing
    for name, row in rows.items():
        if name in old_rows:
            out = out.replace(old_rows[name], row)
        else:  # after the summary table's last row
            last = list(old_rows.values())[-1] if old_rows else "|---|---|---|---|---|---|"
            out = out.replace(last, last + "\n" + row, 1)
            old_rows[name] = row
    for name, sec in secs.items():
        sec = sec.rstrip("\n") + "\n"
        if name in old_secs:
            old = old_secs[name]
            out = out.replace(old, sec + ("\n" if old.endswith("\n\n") else ""))
        else:
            out = out.rstrip("\n") + "\n\n" + sec
    return out


def _kept_results(only: list[str], quick: bool) -> dict[str, dict]:
    """With --only: the last run's results of the same mode, by script (each
    with the date and commit it ran at), to keep beside the rerun ones."""
    if not only or not RAW.exists():
        return {}
    raw = json.loads(RAW.read_text())
    if raw["quick"] != quick:
        return {}
    return {r["script"]: {"date": raw["started"], "commit": raw["header"]["commit"], **r}
            for r in raw["results"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced options per script (see QUICK)")
    ap.add_argument("--only", nargs="+", default=[], metavar="SCRIPT", help="run only these bench_*.py files")
    ap.add_argument("--timeout", type=float, default=0, help="seconds per script (default 900 quick, 6 h full)")
    ap.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    ap.add_argument("--render", action="store_true", help="only rewrite --out from the last run's saved output")
    ap.add_argument("--splice", action="store_true",
                    help="with --only: replace just those scripts' sections (and summary rows) in --out, "
                         "keeping the rest of it as it is (for a checkout without the last run's saved output)")
    args = ap.parse_args()
    if args.render:
        raw = json.loads(RAW.read_text())
        results = [(BENCH / r["script"], r["args"], r) for r in raw["results"]]
        Path(args.out).write_text(report(results, raw["quick"], raw["started"], raw["machine"], raw["header"]))
        print(f"run_all: wrote {args.out} from {RAW}")
        return 0
    from bench.common import machine_line

    timeout = args.timeout or (TIMEOUT_QUICK if args.quick else TIMEOUT_FULL)
    started = time.strftime("%Y-%m-%d %H:%M %Z")
    # The scripts set their own threads and print them; the header keeps the rest.
    machine = re.sub(r" (threads|load\(1m\))=\S+| date=.*$", "", machine_line(threads=1)).removeprefix("machine: ")
    header = {"versions": versions(), "commit": commit()}
    RAW.parent.mkdir(parents=True, exist_ok=True)
    kept = _kept_results(args.only, args.quick)
    rerun = {p.name for p in scripts(args.only)}
    # Every section in report order; a rerun one keeps its earlier result
    # until the new one is in, so an interrupted run loses nothing.
    plan = [[path, kept.get(path.name, {}).get("args", []), kept.get(path.name)] for path in scripts([])
            if path.name in rerun or path.name in kept]

    existing = Path(args.out).read_text() if args.splice and Path(args.out).exists() else None
    if args.splice and not args.only:
        raise SystemExit("--splice needs --only SCRIPT ...: the scripts whose sections it replaces")

    def save() -> None:
        results = [(path, opts, r) for path, opts, r in plan if r is not None]
        if existing is not None:
            done = [(path, opts, r) for path, opts, r in results if path.name in rerun]
            Path(args.out).write_text(splice(existing, done, args.quick, machine, header))
            return
        RAW.write_text(json.dumps({"quick": args.quick, "started": started, "machine": machine, "header": header,
                                   "results": [{"script": p.name, "args": a, **x} for p, a, x in results]},
                                  indent=1))
        Path(args.out).write_text(report(results, args.quick, started, machine, header))

    for item in plan:
        path = item[0]
        if path.name not in rerun:
            continue
        opts = QUICK.get(path.name, []) if args.quick else FULL.get(path.name, [])
        print(f"run_all: {path.name} {' '.join(opts)} (timeout {timeout:.0f} s)", flush=True)
        r = run(path, opts, timeout)
        r.update(date=started, commit=header["commit"])
        print(f"run_all: {path.name}: {r['status']}, {r['wall']:.0f} s", flush=True)
        item[1:] = [opts, r]
        save()  # partial report and raw output as we go: a later timeout loses nothing
    print(f"run_all: wrote {args.out}")
    return 0 if all(r["rc"] == 0 for path, _, r in plan if path.name in rerun) else 1


if __name__ == "__main__":
    sys.exit(main())
