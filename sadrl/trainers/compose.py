"""From YAML and overrides to a checked, frozen config, and the ``python -m sadrl.trainers.<algo>`` command.

Importing this module stores the trainers' schemas in Hydra's ConfigStore (:func:`register`).
:func:`compose_config` composes a trainer's config as the command does (for tests, experiments and
scripts); :func:`typed` builds its dataclasses (:mod:`sadrl.trainers.config`), checking every
range; :func:`command` runs a trainer's ``main`` under Hydra. Every config error is one line
naming the key, e.g. ``config: seed must be a whole number, got 1.5``.
"""

from __future__ import annotations

import dataclasses
import enum
import os
import sys
import typing
from typing import Callable, TypeVar

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

from sadrl.trainers.config import CONFIGS, SCHEMAS, TrainerConfig

__all__ = ["HELP", "SCRATCH_CONFIGS", "register", "compose_config", "typed", "config_text", "config_error", "command"]

T = TypeVar("T", bound=TrainerConfig)
#: Each trainer's config that trains from scratch, as the paper does (``configs/trainers/<name>.yaml``):
#: the trainer's default run except for A2C, whose default starts from a clone (``a2c.yaml``).
SCRATCH_CONFIGS = {"a2c": "a2c_scratch", "ppo": "ppo", "dqn": "dqn", "qrdqn": "qrdqn"}


def _writable(node) -> None:
    """Clear the read-only flag OmegaConf sets on the nodes of frozen dataclasses, so that YAML files
    and overrides can set them (the built dataclasses are frozen again)."""
    OmegaConf.set_readonly(node, None)
    keys = node.keys() if OmegaConf.is_dict(node) else range(len(node)) if OmegaConf.is_list(node) else ()
    for key in keys:
        child = node._get_node(key)
        if OmegaConf.is_config(child):
            _writable(child)


#: ``--help`` of the trainer commands (``hydra/help: trainer``): what can be overridden, and how errors read.
HELP = {
    "app_name": "sadrl.trainers.${hydra.job.name}",
    "header": "python -m ${hydra.help.app_name} [--config-name NAME] [key=value ...]",
    "footer": "Hydra's own options: --hydra-help",
    "template": "${hydra.help.header}\n\n"
                "Every key below can be overridden with key=value (frame counts take 1e6). A key the config lacks,\n"
                "a value of the wrong type or out of range stops the command before anything is built, with one\n"
                "line on stderr naming the key (SADRL_DEBUG=1: the traceback).\n\n"
                "== Config ==\n$CONFIG\n${hydra.help.footer}\n",
}


def register() -> None:
    """Store each trainer's schema (``<algo>_schema``) and the commands' help in Hydra's ConfigStore."""
    store = ConfigStore.instance()
    for algo, schema in SCHEMAS.items():
        node = OmegaConf.structured(schema)
        _writable(node)
        store.store(name=f"{algo}_schema", node=node)
    store.store(group="hydra/help", name="trainer", node=HELP)


register()  # on import: every composition below, and the command, find the schemas


def compose_config(name: str, overrides: list[str] = ()) -> DictConfig:
    """``configs/trainers/<name>.yaml`` with ``key=value`` overrides, as the command composes it.

    Raises:
        ValueError: one line naming the key, for an unknown key, a value of the wrong type or a
            missing value (:func:`config_error`).
    """
    from hydra import compose, initialize_config_dir

    try:
        with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
            return compose(name, overrides=list(overrides))
    except Exception as e:
        message = config_error(e)
        if message is None:
            raise
        raise ValueError(message) from e


def typed(cfg: DictConfig | T, schema: type[T]) -> T:
    """``cfg`` as the frozen dataclasses of ``schema`` (e.g. :class:`~sadrl.trainers.config.A2CConfig`).

    Raises:
        ValueError: ``config: KEY ...`` for an unknown key, a missing value or one out of range.
    """
    if isinstance(cfg, schema):
        return cfg
    if OmegaConf.get_type(cfg) is not schema:
        try:
            cfg = OmegaConf.merge(OmegaConf.structured(schema), cfg)
        except OmegaConfBaseException as e:
            raise ValueError(config_error(e)) from None
    return _build(schema, cfg, "")


def config_text(cfg: DictConfig | TrainerConfig) -> str:
    """The config as YAML (what checkpoints and experiment results keep)."""
    return OmegaConf.to_yaml(cfg)


def _strip_optional(kind):
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    return args[0] if typing.get_origin(kind) is typing.Union and len(args) == 1 else kind


def _build(cls: type, node: DictConfig, where: str):
    """The dataclass ``cls`` from ``node``; errors name the key below ``where``."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [key for key in node.keys() if key not in names]
    if unknown:
        raise ValueError(f"config: unknown key {where + str(unknown[0])!r} (known here: {', '.join(names)})")
    values = {}
    for name in names:
        try:
            value = node[name]
        except MissingMandatoryValue:
            raise ValueError(f"config: {where}{name} must be set") from None
        kind = _strip_optional(hints[name])
        if dataclasses.is_dataclass(kind) and value is not None:
            value = _build(kind, value, f"{where}{name}.")
        elif isinstance(value, ListConfig):
            value = tuple(value) if typing.get_origin(kind) is tuple else list(value)
        values[name] = value
    try:
        return cls(**values)
    except ValueError as e:  # "<Class>.<field> ..." from a __post_init__, the class's or a base's
        text = str(e)
        prefix = next((f"{c.__name__}." for c in cls.__mro__ if text.startswith(f"{c.__name__}.")), None)
        raise ValueError(f"config: {where}{text[len(prefix):]}" if prefix
                         else f"config: {where.rstrip('.')}: {text}") from None


def _field_type(key: str):
    """The annotated type at a dotted ``key`` of any trainer schema, or None."""
    for schema in SCHEMAS.values():
        kind = schema
        for part in key.split("."):
            fields = typing.get_type_hints(kind) if dataclasses.is_dataclass(kind) else {}
            if part not in fields:
                break
            kind = _strip_optional(fields[part])
        else:
            return kind
    return None


def _expected(kind) -> str:
    """What a value of type ``kind`` must be, in words."""
    if isinstance(kind, type) and issubclass(kind, enum.Enum):
        names = [m.name for m in kind]
        return f"must be {', '.join(names[:-1])} or {names[-1]}"
    return {int: "must be a whole number", float: "expects float (a number)", bool: "expects true or false",
            str: "expects a string"}.get(kind, f"expects {getattr(kind, '__name__', kind)}")


def config_error(error: BaseException) -> str | None:
    """One line for a composition error (Hydra's or OmegaConf's, any in ``error``'s chain) naming the key,
    or None when ``error`` is none of those."""
    from hydra.errors import HydraException

    chain, e = [], error
    while e is not None:
        chain.append(e)
        e = e.__cause__ or e.__context__
    omega = next((e for e in chain if isinstance(e, OmegaConfBaseException) and getattr(e, "full_key", None)), None)
    if omega is not None:
        key, value, text = str(omega.full_key), omega.value, str(omega).splitlines()[0]
        if "not Optional" in text or "does not support deletion" in text:
            return f"config: {key} must be set (it cannot be removed or null)"
        if "not in" in text or "Key '" in text and "not" in text:
            return f"config: unknown key {key!r}"
        kind = _field_type(key)
        if kind is not None and "read-only" not in text:
            return f"config: {key} {_expected(kind)}, got {value!r}"
        return f"config: {key}: {text}"
    hydra = next((e for e in chain if isinstance(e, (HydraException, OmegaConfBaseException))), None)
    if hydra is None:
        return None
    text = str(hydra)
    if getattr(hydra, "override", None):  # an override that does not parse
        text = f"override {hydra.override!r}: {text}"
    lines = [line for line in text.splitlines() if not line.strip().startswith(("full_key:", "object_type="))]
    return " ".join(" ".join(lines).split())


def _in_job_folder(cfg: DictConfig, prog: str) -> DictConfig:
    """In a Hydra multirun, a relative ``checkpoint.path`` moved into the job's output folder (said in
    one line on stderr), so that the jobs do not write over each other's checkpoints."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hydra_cfg = HydraConfig.get()
    try:
        path = cfg.checkpoint.path
    except OmegaConfBaseException:  # missing or unresolvable: main says which key
        return cfg
    if hydra_cfg.mode is RunMode.MULTIRUN and isinstance(path, str) and not os.path.isabs(path):
        cfg.checkpoint.path = os.path.join(hydra_cfg.runtime.output_dir, path)
        print(f"{prog}: job {hydra_cfg.job.num}: checkpoints to {cfg.checkpoint.path}", file=sys.stderr)
    return cfg


def command(algo: str, main: Callable[[DictConfig], dict]) -> None:
    """Run ``main`` as ``python -m sadrl.trainers.<algo> [key=value ...]``: Hydra composes
    ``configs/trainers/<algo>.yaml`` (or ``--config-name``) with the overrides (``--help`` lists them);
    with ``--multirun`` each job's relative ``checkpoint.path`` lies in its output folder.

    A user error ends the command with one line ``sadrl.trainers.<algo>: MESSAGE`` on stderr
    (:mod:`sadrl.errors`) and a non-zero exit status (2 for a config that does not compose);
    ``SADRL_DEBUG=1`` shows the traceback instead.
    """
    import hydra

    from sadrl.errors import UsageError, debug_requested, exits_on_user_error, report

    prog = f"sadrl.trainers.{algo}"

    def run(cfg: DictConfig) -> None:
        main(_in_job_folder(cfg, prog))

    run.__module__ = prog  # Hydra names the job (its log, --help) after the task function's module
    task = exits_on_user_error(prog)(run)
    before = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra raises its errors instead of printing them over several lines
    try:
        hydra.main(config_path=str(CONFIGS), config_name=algo, version_base="1.3")(task)()
    except Exception as e:
        message = config_error(e)
        if message is None or before is not None:
            raise
        if debug_requested():
            raise ValueError(message) from e
        raise SystemExit(report(UsageError(message), prog)) from None
    finally:
        if before is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
