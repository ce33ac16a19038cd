"""Stand-in runners for the sweep's tests, selected with
``runner=tests.sweep_runners:NAME``. They really run inside the sweep's worker
processes, so a SIGKILL or a segfault here is a real worker death.

Behaviour is set through ``+task.options.KEY=VALUE`` (RunSpec.task_options):
sleep (seconds per job), pid_dir (a folder where each job writes its pid), fail_net /
fail_width (which jobs misbehave), marker_dir (where once-only faults remember that
they already fired), gate / gate_seed (jobs that wait for a file, see :func:`fake`).
"""
from __future__ import annotations

import ctypes
import os
import signal
import time
from pathlib import Path


def fake(spec, on_update=None):
    """Records of the documented shape, after ``sleep`` seconds; seed 1 of a
    job with net == diverge_net is 'diverged' (a result, not a failure).

    ``gate`` (a path) holds the jobs whose lowest seed is ``gate_seed`` or more
    until that file exists: a test that kills the driver while such jobs run
    is sure that the sweep cannot have finished first, however slow or fast
    the machine; it creates the file before the rerun."""
    opts = spec.task_options
    if opts.get("pid_dir"):  # where a test finds the job's process
        Path(opts["pid_dir"], f"{os.getpid()}.pid").write_text(str(os.getpid()))
    time.sleep(float(opts.get("sleep", 0.0)))
    if opts.get("gate") and min(spec.member_seeds) >= int(opts.get("gate_seed", 0)):
        while not Path(opts["gate"]).exists():
            time.sleep(0.05)
    if on_update is not None:
        on_update(1, {"episode_return": [1.0] * len(spec.member_seeds)})
    return [_record(spec, seed, "diverged" if (seed == 1 and spec.net == opts.get("diverge_net"))
                    else "ok") for seed in spec.member_seeds]


def unpicklable(spec, on_update=None):
    """The selected jobs return a record holding a lambda, which cannot be sent
    back to the driver; fake otherwise."""
    records = fake(spec, on_update)
    if _selected(spec):
        records[0]["metrics"] = {"callback": lambda: None}
    return records


def raising(spec, on_update=None):
    """Raises for the jobs whose net/width match fail_net/fail_width; fake otherwise."""
    if _selected(spec):
        raise RuntimeError(f"deliberate failure in {spec.net} {spec.topology}")
    return fake(spec, on_update)


def die_once(spec, on_update=None):
    """The first attempt of a selected job kills its own worker process mid-job,
    by SIGKILL (net snn) or by a real segmentation fault (other nets); the
    retry succeeds."""
    if spec.net == "snn":
        _once(spec, lambda: os.kill(os.getpid(), signal.SIGKILL))
    else:
        _once(spec, lambda: ctypes.string_at(0))
    return fake(spec, on_update)


def hang_once(spec, on_update=None):
    """The first attempt of a selected job hangs (sleeps ``hang`` seconds, far
    past any time limit the test sets); the retry succeeds."""
    _once(spec, lambda: time.sleep(float(spec.task_options.get("hang", 600))))
    return fake(spec, on_update)


def _once(spec, fault) -> None:
    if not _selected(spec):
        return
    marker = Path(spec.task_options["marker_dir"]) / f"{spec.net}-{'x'.join(map(str, spec.topology))}-{spec.member_seeds[0]}"
    if not marker.exists():
        marker.touch()
        time.sleep(float(spec.task_options.get("sleep", 0.0)))  # "mid-job"
        fault()


def _selected(spec) -> bool:
    opts = spec.task_options
    return spec.net == opts.get("fail_net", spec.net) and spec.topology[0] == int(
        opts.get("fail_width", spec.topology[0]))


def heap_probe(spec, on_update=None):
    """fake, with ``metrics.mmapped_bytes``: how much more glibc mapped apart
    from its heap (``mallinfo2().hblkhd``) for a fresh 64 MB block (nothing
    when freed memory is kept, executor.keep_freed_memory)."""

    class MallInfo2(ctypes.Structure):
        _fields_ = [(name, ctypes.c_size_t) for name in
                    ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                     "fordblks", "keepcost")]

    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = MallInfo2
    libc.malloc.restype = ctypes.c_void_p
    before = libc.mallinfo2().hblkhd
    block = libc.malloc(64 << 20)
    mapped = libc.mallinfo2().hblkhd - before
    libc.free(ctypes.c_void_p(block))
    records = fake(spec, on_update)
    for r in records:
        r["metrics"]["mmapped_bytes"] = mapped
    return records


def _record(spec, seed: int, status: str) -> dict:
    return {"seed": seed, "status": status, "reason": "non-finite loss" if status == "diverged" else None,
            "eval_return": 100.0 + seed, "eval_return_best": None, "eval_loss": None, "train_seconds": 0.01,
            "eval_seconds": 0.001, "n_params": 10 * sum(spec.topology), "device": spec.device,
            "metrics": {"threads": spec.threads}, "curve": {"update": [1], "episode_return": [1.0]}}


class Stopped(Exception):
    """Raised by :func:`stop_at`: the attempt ends there, as a kill would end it."""


def stop_at(args, on_update=None):
    """A job hook (``Attempt.hook``) that ends the attempt after update ``args["update"]``."""
    def hooked(update, row):
        if on_update is not None:
            on_update(update, row)
        if update == args["update"]:
            raise Stopped(f"stopped after update {update}")
    return hooked


def env_probe(spec, on_update=None):
    """fake, with the worker's TORCHINDUCTOR_CACHE_DIR in each record's metrics."""
    records = fake(spec, on_update)
    for r in records:
        r["metrics"]["inductor_cache"] = os.environ.get("TORCHINDUCTOR_CACHE_DIR")
    return records


def long_first_allocation(spec, on_update=None):
    """The real runner (runners:run_group), except that in a Slurm job's
    first allocation the hook of update 3 returns only ``hold_until`` seconds
    after the job started (``+task.options`` is not used: it would reach the
    environment). So Slurm's warning before the time limit certainly arrives
    while the job is mid-run, however fast the machine is."""
    import subprocess

    from runners import run_group

    hold_until = float(os.environ.get("SWEEP_TEST_HOLD_UNTIL", "0"))
    job = os.environ.get("SLURM_JOB_ID")
    if not job or not hold_until or os.environ.get("SLURM_RESTART_COUNT", "0") != "0":
        return run_group(spec, on_update=on_update)
    info = subprocess.run(["scontrol", "show", "job", "-o", job], capture_output=True, text=True).stdout
    start = time.mktime(time.strptime(info.split("StartTime=")[1].split()[0], "%Y-%m-%dT%H:%M:%S"))

    def hold(update, row):
        if update == 3:
            while time.time() < start + hold_until:
                time.sleep(0.5)
        if on_update is not None:
            on_update(update, row)

    return run_group(spec, on_update=hold)
