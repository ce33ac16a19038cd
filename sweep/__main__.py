"""``python -m sweep +experiment=NAME [key=value ...]``

Overrides use Hydra's syntax: ``task=ant``, ``seeds=5``,
``grid.topologies='[[64],[64,64]]'``, ``grid.nets='[ann,snn]'``,
``snn.decay=0.3``, ``ppo.updates=50``, ``executor=ray``,
``executor.workers=4``, ``device=cuda``, ``seeds_per_job=4``,
``max_attempts=2``, ``results_dir=PATH``, ``dry_run=true``, ``report=false``.
``--cfg`` prints the composed config and exits.

Experiments (conf/experiment/, each a ``# @package _global_`` delta):
``cartpole_grid``, ``ant_grid``, ``tracking_grid`` (the paper's grids, 30
topologies x 20 seeds x 2 network types = 1200 runs each); ``quick`` (a
reduced Cartpole grid for a 2-core CPU, 36 runs, ending in the full report);
``smoke`` (a few tiny runs, seconds); ``antv4_popsan`` is added by the PopSAN
issue; ``cartpole_search``, ``ant_search``: an Optuna study over net type,
depth, width and SNN neuron parameters instead of the grid (sweep/search.py;
``search.n_trials=N``, ``search.sampler=random``, ``search.pruner=none``).

The sweep folder (``results/NAME``, or ``results_dir``) holds ledger.sqlite
(docs/ledger.md), sweep.log and the report. The same command again resumes.

Hydra's compose API is used rather than ``@hydra.main`` so that nothing is
written (no outputs/ folder) before the config is valid. Exit codes: 0 all
runs have results, 1 some failed, 2 bad config or sweep folder in use,
130 interrupted.
"""
from __future__ import annotations

import dataclasses
import os
import sys

# Workers inherit this: OpenMP threads that spin-wait on shared cores slow
# torch and MuJoCo's batch threads by ~30% and swing timings (SPEC §6).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# And these (read by glibc when a worker starts): keep freed tensor memory in
# the heap instead of returning every large block to the kernel, which then
# page-faults it back in zeroed at the next allocation. Measured on the
# Cartpole ANN [512]*4: 166k page faults and 8% of the CPU time per update
# spent in the kernel, none with these. Results are unchanged.
os.environ.setdefault("MALLOC_MMAP_THRESHOLD_", str(4 << 30))
os.environ.setdefault("MALLOC_TRIM_THRESHOLD_", str(4 << 30))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0
    show_cfg = "--cfg" in argv
    argv = [a for a in argv if a != "--cfg"]

    from sweep.config import ConfigError, load

    try:
        cfg = load(argv)
        if show_cfg:
            from omegaconf import OmegaConf

            print(OmegaConf.to_yaml(dataclasses.asdict(cfg)))
            return 0
        from sweep.driver import run

        return run(cfg, argv)
    except ConfigError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
