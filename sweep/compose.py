"""Composing the sweep's config with Hydra: conf/config.yaml, the command
line's overrides and the schema (sweep/schema.py) into a validated
:class:`SweepConfig`, or one :class:`ConfigError` line."""
from __future__ import annotations

import dataclasses
from typing import Any

from omegaconf import DictConfig, OmegaConf

from runners.tasks import REGISTRY
from sweep import schema
from sweep.hydra_errors import one_line
from sweep.schema import AXIS_SECTIONS, GROUPS, ArmConfig, ConfigError, SweepConfig, bad_value, options
from sweep.validation import validate

def _register() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="sweep_schema", node=SweepConfig)


def compose(overrides: list[str]) -> DictConfig:
    """Compose conf/config.yaml with command-line overrides: Hydra's config,
    typed by the schema (its nodes are SweepConfig's); ConfigError on any problem."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    plain = _precheck(overrides)
    _register()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(schema.CONF_DIR), version_base="1.3"):
            extra = schema.search_dirs()[1:]  # the user's (--config-dir) and the task plug-ins' YAML
            return hydra_compose(config_name="config", overrides=[*overrides, *(
                [f"hydra.searchpath=[{','.join(repr(f'file://{d}') for d in extra)}]"] if extra else [])])
    except Exception as e:  # Hydra/OmegaConf raise many types; all mean "bad config"
        raise ConfigError(one_line(e, plain)) from e


def load(overrides: list[str]) -> SweepConfig:
    """Compose and validate: the typed config, or ConfigError."""
    return _typed(compose(overrides))


def load_each(overrides: list[str], key: str, values: list[str]) -> list[SweepConfig]:
    """``[load([*overrides, f"{key}={v}"]) for v in values]``, composing once:
    each value, parsed as Hydra parses an override, is set on a copy of the
    composed config. A value that does not go in that way (a wrong type, an
    unknown key) or does not validate is loaded in full, which raises the same
    ConfigError a plain override would."""
    import copy

    from hydra.core.override_parser.overrides_parser import OverridesParser

    base, parser, out = compose(overrides), OverridesParser.create(), []
    for value in values:
        try:
            (override,) = parser.parse_overrides(overrides=[f"{key}={value}"])
            cfg = copy.deepcopy(base)
            OmegaConf.update(cfg, key, override.value(), merge=False)
            out.append(_typed(cfg))
        except Exception:
            out.append(load([*overrides, f"{key}={value}"]))
    return out


def _typed(cfg: DictConfig) -> SweepConfig:
    """The composed config as the schema's dataclasses, with the registry's nets, validated."""
    try:  # interpolations resolved, a missing mandatory value named
        obj = OmegaConf.to_object(cfg)
    except Exception as e:
        raise ConfigError(one_line(e)) from e
    obj.arms = {str(name): _arm(str(name), value) for name, value in obj.arms.items()}
    if not obj.task.nets and obj.task.name in REGISTRY:  # the registry says which nets a task trains
        obj.task.nets = list(REGISTRY[obj.task.name].nets)
    validate(obj)
    return obj


def _arm(name: str, value: Any) -> ArmConfig:
    """An ``arms`` entry as its dataclass; ConfigError naming a key it does not have."""
    allowed = [f.name for f in dataclasses.fields(ArmConfig)]
    if not isinstance(value, dict) or set(value) - set(allowed) or "net" not in value:
        extra = sorted(set(value) - set(allowed)) if isinstance(value, dict) else []
        raise ConfigError(f"arms.{name}{'.' + extra[0] if extra else ''}: allowed: a mapping with net "
                          f"(a net of the task) and optionally settings")
    if not isinstance(value.get("settings", {}), dict):
        raise ConfigError(f"arms.{name}.settings: allowed: a mapping of sections ({', '.join(AXIS_SECTIONS)})")
    return ArmConfig(net=str(value["net"]), settings=dict(value.get("settings", {})))


def _precheck(overrides: list[str]) -> dict[str, str]:
    """Name unknown keys, group options and the mistakes Hydra reports only in
    prose ourselves, from the parsed overrides: Hydra's own messages run to
    many lines and do not list what is allowed. Returns the overrides that
    set a key without a leading +, by key (for :func:`one_line`'s hint)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    parsed = []
    for text in overrides:  # one at a time, so the message can name the bad one
        try:
            parsed += parser.parse_overrides(overrides=[text])
        except Exception as e:
            raise ConfigError(f"cannot parse '{text}': {one_line(e)} "
                              "(quote lists in the shell: grid.topologies='[[64],[64,64]]')") from e
    experiment_added = any(o.key_or_group == "experiment" and (o.is_add() or o.is_force_add()) for o in parsed)
    for o in parsed:
        key = o.key_or_group
        if key.split(".")[0] == "hydra":
            raise ConfigError(f"{key}: not used; sweep runs without Hydra's runtime (no run folder, no job "
                              "settings); allowed: results_dir=PATH for where everything is written")
        group = key in GROUPS and "." not in key
        if not group:
            _check_key(key)
        if o.is_sweep_override():  # only -m makes an axis, and sweep/__main__.py takes those out first
            _refuse_sweep(o, group)
        if key == "task" and o.is_delete():  # the run names, PPO settings and nets all come from the task
            raise ConfigError(f"task: '{o.input_line}' removes the task, and a sweep trains one; "
                              f"allowed: {', '.join(options(key))} (task=NAME)")
        if group and not o.is_delete():
            if key == "experiment" and not experiment_added:
                raise ConfigError(f"experiment: '{o.input_line}' replaces an experiment, but conf/config.yaml "
                                  "names none; allowed: +experiment=NAME (an experiment is added)")
            choices, value = options(key), o.value()
            for v in value if isinstance(value, list) else [value]:
                if isinstance(v, str) and v not in choices:
                    bad_value(key, repr(v), choices)
    return {o.key_or_group: o.input_line for o in parsed if not (o.is_add() or o.is_force_add() or o.is_delete())}


def _refuse_sweep(o, group: bool) -> None:
    """ConfigError for a sweep override (``KEY=A,B``, ``range(...)``, ...) outside ``-m``."""
    from hydra.core.override_parser.types import ValueType

    key, text = o.key_or_group, o.input_line
    simple = o.value_type == ValueType.SIMPLE_CHOICE_SWEEP
    if group:
        allowed = [f"one {key} per sweep"]
    elif simple and _is_list(key):
        allowed = [f"a list, in brackets and quotes: {key}='[{','.join(o.sweep_string_iterator())}]'"]
    else:
        allowed = ["one value"]
    if (key.split(".")[0] in AXIS_SECTIONS and "." in key
            and o.value_type not in (ValueType.INTERVAL_SWEEP, ValueType.GLOB_CHOICE_SWEEP)):
        allowed.append(f"an extra grid axis, -m first: -m {text.lstrip('+~')}")
    raise ConfigError(f"{key}: {text.partition('=')[2]} is {'several values' if simple else 'a sweep'}; "
                      f"allowed: {', or '.join(allowed)}")


def _is_list(dotted: str) -> bool:
    """Whether the schema types ``dotted`` (a known key) as a list."""
    import typing

    node: Any = SweepConfig
    for part in dotted.split("."):
        if not (isinstance(node, type) and dataclasses.is_dataclass(node)):
            return False
        node = typing.get_type_hints(node).get(part)
    return typing.get_origin(node) is list


def _check_key(dotted: str) -> None:
    node: Any = SweepConfig
    walked = []
    for part in dotted.split("."):
        if not (isinstance(node, type) and dataclasses.is_dataclass(node)):
            return  # inside a free-form dict (task.options, executor.slurm): anything goes
        fields = {f.name: f for f in dataclasses.fields(node)}
        if part not in fields:
            where = ".".join(walked)
            allowed = sorted(fields) + ([] if walked else ["experiment (with +)"])
            raise ConfigError(f"unknown key '{dotted}'" + (f" (in '{where}')" if where else "")
                              + f"; allowed: {', '.join(allowed)}")
        walked.append(part)
        node = _field_type(node, fields[part])


def _field_type(cls, f):
    import typing

    hints = typing.get_type_hints(cls)
    t = hints.get(f.name)
    return t if isinstance(t, type) and dataclasses.is_dataclass(t) else None
