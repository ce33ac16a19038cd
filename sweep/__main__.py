"""``python -m sweep +experiment=NAME [key=value ...]``: run, resume or plan a sweep.

parse the command line -> compose and validate the config (sweep/compose.py)
-> the grid (sweep/grid.py) or, with ``search.enabled``, the Optuna search
(sweep/search.py).

Overrides use Hydra's syntax (``task=ant``, ``seeds=5``,
``grid.topologies='[[64],[64,64]]'``, ``executor=ray``, ``dry_run=true``);
``--help`` lists the experiments and every config group's options from
``conf/`` (and from the user's own folder, ``--config-dir DIR``, searched
after it); ``--cfg job [--package KEY]`` prints the composed config as
Hydra's ``--cfg`` does; ``-m`` makes each sweep override (``KEY=A,B``,
``choice()``, ``range()``) an extra grid axis. Flags are read by Hydra's own
command-line parser, overrides by its override parser; Hydra flags sweep does
not take (``--info``, ``hydra.*`` settings, ...) are one line saying what to
use instead.

Hydra's compose API is used rather than ``@hydra.main`` so that nothing is
written (no outputs/ folder) before the config is valid. Exit codes: 0 all
runs have results, 1 some failed, 2 bad config or sweep folder in use,
130 interrupted.
"""
from __future__ import annotations

import dataclasses
import os
import re
import sys
import textwrap

# Workers inherit this: OpenMP threads that spin-wait on shared cores slow
# torch and MuJoCo's batch threads by ~30% and swing timings (docs/executors.md#threads-and-timing-on-shared-cores).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


UNSUPPORTED = {
    "info": (("--info", "-i"), "use --help (groups, options, experiments) or --cfg job (the composed config)"),
    "shell_completion": (("--shell-completion", "-sc"), "--help lists every group and option"),
    "config_path": (("--config-path", "-cp"), "add a folder of your own with --config-dir DIR (DIR/experiment/NAME.yaml)"),
    "config_name": (("--config-name", "-cn"),
                    "the primary config is conf/config.yaml; choose a delta with +experiment=NAME"),
    "experimental_rerun": (("--experimental-rerun",), "rerun the same command: the sweep resumes from its ledger"),
    "hydra_help": (("--hydra-help",), "sweep runs without Hydra's runtime; --help describes its command line"),
}
"""Hydra's flags sweep does not take, by the name Hydra's parser gives them:
their spellings (the refusal names the one typed) and what to use instead."""
FLAGS = "--help, --config-dir DIR, --cfg [job|all], --resolve, --package KEY, -m"


_SENTENCE_END = re.compile(r"(?<!\bFig)(?<!\bEq)(?<!\bal)(?<!\be\.g)(?<!\bi\.e)(?<!\bvs)[.?!](?=\s+[A-Z(]|\s*$)")


def summary_line(yaml_text: str) -> str:
    """An experiment's description for --help: the first sentence of the
    comment block that opens its YAML, whole (never cut mid-sentence), without
    references to the project's own work items; a very long sentence loses its
    parentheses, then what follows its first semicolon."""
    block = []
    for line in yaml_text.splitlines()[1:]:  # line 1 is Hydra's "# @package _global_"
        if not line.startswith("#"):
            break
        if not line.strip("# "):
            if block:
                break
            continue
        block.append(line.lstrip("#").strip())
    text = _first_sentence(" ".join(block))
    if len(text) > 200:  # the parentheses go first, then what follows a semicolon
        text = _first_sentence(re.sub(r"\s*\([^()]*\)", "", re.sub(r"\s*\([^()]*\)", "", text)))
        if len(text) > 200 and ";" in text:
            text = text[:text.index(";")].rstrip() + "."
    return text


def _first_sentence(text: str) -> str:
    """Up to the first sentence end outside parentheses."""
    for end in _SENTENCE_END.finditer(text):
        if text.count("(", 0, end.start()) == text.count(")", 0, end.start()):
            return text[:end.end()]
    return text


def usage() -> str:
    """--help: the command line, every config group with its options, the experiments."""
    from sweep.schema import GROUPS, options, search_dirs

    lines = ["sweep - architecture sweeps of spiking and ordinary PPO agents: run, resume or plan one.", "",
             "Usage: python -m sweep [--config-dir DIR] +experiment=NAME [key=value ...] [--cfg job [--package KEY]] "
             "[--help]",
             "  --config-dir DIR: also search DIR, laid out as conf/ (DIR/experiment/NAME.yaml, DIR/ppo/NAME.yaml).",
             "", "Experiments (+experiment=NAME):"]
    for name in options("experiment"):
        text = next(p for d in search_dirs() for p in [d / "experiment" / f"{name}.yaml"] if p.is_file()).read_text()
        lines += textwrap.wrap(summary_line(text), width=100, initial_indent=f"  {name:<22} ",
                               subsequent_indent=" " * 25) or [f"  {name}"]
    lines += ["", "Config groups (GROUP=OPTION):"]
    for group in GROUPS:
        if group != "experiment":
            lines.append(f"  {group:<10} {', '.join(options(group))}")
    lines += ["", "Any field can be overridden (key=value; lists quoted: grid.topologies='[[64],[64,64]]').",
              "dry_run=true prints the plan and writes nothing. The same command again resumes.",
              "python -m sweep verify RESULTS_DIR [--runs N | --run ID]: retrain finished runs, compare bits.",
              "python -m sweep status RESULTS_DIR [--cells] [--json] [--traceback JOB]: what a sweep is doing "
              "(read-only; works while it runs).",
              "Exit codes: 0 every run has a result, 1 some failed, 2 bad config or folder in use, 130 interrupted."]
    return "\n".join(lines)


def parse_command_line(argv: list[str]):
    """Hydra's flags and overrides, read by Hydra's own parser (the one
    ``@hydra.main`` uses; hydra-core is pinned in pyproject.toml), flags and
    overrides in any order: the namespace's ``overrides``, ``cfg``,
    ``package``, ``multirun``, ``help``. ``--cfg`` alone means ``--cfg job``;
    ``--resolve`` changes nothing (the composed config is always resolved).
    ConfigError, one line, for a flag sweep does not take."""
    from hydra._internal.utils import get_args_parser

    from sweep.schema import ConfigError

    if "--version" in argv:  # its argparse action prints Hydra's version and exits while parsing
        raise ConfigError("--version: not supported; see pip show sweep")
    parser = get_args_parser()
    parser.allow_abbrev = False  # --pack is a typo, not --package

    def refuse(message: str):
        raise ConfigError(message)

    parser.error = refuse  # argparse would print its usage and exit
    argv = list(argv)
    for i, a in enumerate(argv):  # sweep's bare --cfg is Hydra's --cfg job
        if a in ("--cfg", "-c") and (i + 1 == len(argv) or argv[i + 1] not in ("job", "hydra", "all")):
            argv.insert(i + 1, "job")
            break
    args, unknown = parser.parse_known_intermixed_args(argv)
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown flag; allowed: {FLAGS}")
    for name, (spellings, instead) in UNSUPPORTED.items():
        if getattr(args, name) not in (None, False):
            typed = next((a.split("=")[0] for a in argv if a.split("=")[0] in spellings), spellings[0])
            raise ConfigError(f"{typed}: not supported; {instead}")
    if args.cfg == "hydra":
        raise ConfigError("--cfg hydra: not supported; sweep composes without Hydra's runtime config, so there is "
                          "none to show; use --cfg job")
    return args


AXIS_FORMS = "A,B, choice(A,B), range(START,STOP[,STEP]), sort(A,B)"
"""The sweep overrides a -m grid axis may be (Hydra's override grammar)."""


def _axes(argv: list[str], multirun: bool) -> tuple[list[str], dict[str, list[str]] | str | None]:
    """With -m / --multirun, every sweep override (Hydra's grammar:
    ``KEY=A,B``, ``choice(A,B)``, ``range(START,STOP[,STEP])``, ``sort(...)``)
    is an extra grid axis, parsed by Hydra's own override parser; the other
    overrides are returned as they are. Instead of the axes, the one line
    refusing a sweep no grid axis can be (an interval, a glob, a shuffle)."""
    if not multirun:
        return argv, None
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ChoiceSweep
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    rest, axes = [], {}
    for a in argv:
        try:
            (override,) = parser.parse_overrides([a])
        except (ValueError, HydraException):
            rest.append(a)  # what composing will report in one line
            continue
        if not override.is_sweep_override():
            rest.append(a)
            continue
        value = override.value()
        if isinstance(value, ChoiceSweep) and value.shuffle:
            return rest, f"sweep: -m {a}: shuffle() orders the axis anew on every run; allowed: {AXIS_FORMS}"
        try:
            axes[override.key_or_group] = list(override.sweep_string_iterator())
        except HydraException:
            return rest, f"sweep: -m {a}: not a list of values; allowed: {AXIS_FORMS}"
    return rest, axes


def _typed_axes(argv: list[str], axes: dict[str, list[str]]) -> dict[str, list]:
    """The axis values as the config types them, each checked as a plain
    override first (its key, type and range)."""
    from sweep.compose import load_each
    from sweep.schema import AXIS_SECTIONS, ConfigError

    typed: dict[str, list] = {}
    for key, values in axes.items():
        if key.split(".")[0] not in AXIS_SECTIONS or "." not in key:
            raise ConfigError(f"-m {key}: not a grid axis; allowed: a setting under "
                              f"{', '.join(s + '.' for s in AXIS_SECTIONS)} (grid.nets and grid.topologies "
                              "already take lists: grid.nets='[ann,snn]')")
        typed[key] = []
        for cfg in load_each(argv, key, values):  # ConfigError names the key and what is allowed
            node = dataclasses.asdict(cfg)
            for part in key.split("."):
                node = node[part]
            typed[key].append(node)
        if len(set(map(repr, typed[key]))) != len(typed[key]):
            raise ConfigError(f"-m {key}: values {values} repeat one another")
    return typed


def _print_cfg(cfg, package: str | None) -> None:
    """--cfg job [--package KEY]: the composed config (or one key of it) as YAML."""
    from omegaconf import OmegaConf

    from sweep.schema import ConfigError

    tree = OmegaConf.create(dataclasses.asdict(cfg))
    if package and package != "_global_":  # as Hydra's --cfg shows a package
        node = OmegaConf.select(tree, package)
        if node is None:
            raise ConfigError(f"--package {package}: no such key in the composed config")
        if not OmegaConf.is_config(node):
            print(node)
            return
        print(f"# @package {package}")
        tree = node
    print(OmegaConf.to_yaml(tree), end="")


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except BrokenPipeError:  # `python -m sweep ... dry_run=true | head`: the reader took what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return 1


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = list(argv)  # as typed, -m included: what the ledger records as the command
    if argv and argv[0] == "verify":  # retrain finished runs and compare (sweep/verify.py)
        from sweep.verify import main as verify

        return verify(argv[1:])
    if argv and argv[0] == "status":  # what a sweep is doing, read-only (sweep/status.py)
        from sweep.status import main as status

        return status(argv[1:])
    if not argv:
        print(usage(), file=sys.stderr)
        print("\nsweep: no experiment given; the defaults alone are the full 1200-run Cartpole grid: "
              "say +experiment=cartpole_grid (or another) to run a sweep", file=sys.stderr)
        return 2

    from sweep.schema import ConfigError, use_config_dirs

    try:
        args = parse_command_line(argv)
        use_config_dirs([args.config_dir] if args.config_dir else [])
    except ConfigError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2
    if args.help:
        print(usage())
        return 0
    argv, axes = _axes(args.overrides, args.multirun)
    if isinstance(axes, str):
        print(axes, file=sys.stderr)
        return 2

    from sweep.compose import load
    from sweep.validation import validate

    try:
        cfg = load(argv)
        if axes is not None:
            cfg.axes = {**cfg.axes, **_typed_axes(argv, axes)}
            validate(cfg)
        if args.cfg:
            _print_cfg(cfg, args.package)
            return 0
        if cfg.search.enabled:  # an Optuna study instead of the grid, through the same session and loop
            from sweep import search as mode
        else:
            from sweep import grid as mode
        return mode.run(cfg, command)
    except ConfigError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
