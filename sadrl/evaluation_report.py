"""``sadrl evaluate``: policies by name, checkpoint or Python path, on scenario sets; Markdown and CSV out."""

from __future__ import annotations

import csv
import importlib
import io
from pathlib import Path

import torch
import yaml
from tensordict.nn import TensorDictModuleBase

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.metrics import REASONS
from sadrl.evaluate import EvalResult, evaluate, evaluate_policies
from sadrl.io import STDERR, atomic_write_text, progress_bar

__all__ = ["load_policy", "load_splits", "evaluate_sets", "markdown_table", "csv_text"]

BASELINES = ("maintain", "random", "random-per-step", "untrained", "rule-based", "search")


def load_policy(spec: str, bank: ScenarioBank) -> tuple[TensorDictModuleBase, bool]:
    """A policy from a baseline name, an option's name, a trainer checkpoint (``.pt``) or
    ``module:attribute``, and whether it picks options (True; False for a continuous-control checkpoint).

    An option's name (``"change_right/maintain"``, one of :data:`~sadrl.modules.options.OPTIONS`) is
    the policy that always asks for that option (the shield replaces it where it is not allowed).
    ``module:attribute`` names a ``TensorDictModule`` or a function of no arguments that returns one.
    ``search`` is the oracle that knows each scenario's future: in every scenario of ``bank`` the plan
    the solvability search finds (:func:`~sadrl.scenarios.search.search`, with the default options and
    shield), the rule-based driver where it finds none; it holds for that bank only.
    """
    from sadrl.modules.baselines import ConstantOption, RandomOption, RuleBasedDriver, maintain_policy, untrained_actor
    from sadrl.modules.options import OPTIONS

    if spec in OPTIONS:
        return ConstantOption(spec), True
    if spec == "maintain":
        return maintain_policy(), True
    if spec == "random":
        return RandomOption(seed=0), True
    if spec == "random-per-step":
        return RandomOption(seed=0, per_step=True), True
    if spec == "untrained":
        from sadrl.modules.hierarchy import make_env

        return untrained_actor(make_env(bank, batch_size=1)[0]), True
    if spec == "rule-based":
        return RuleBasedDriver(), True
    if spec == "search":
        from sadrl.scenarios.search import search
        from sadrl.trainers.teachers import PlanDriver

        return PlanDriver(search(bank.to("cpu")).plan, RuleBasedDriver(), float(bank.dt[0])), True
    if spec.endswith(".pt"):
        return checkpoint_policy(spec, bank)
    if ":" in spec:
        module, _, attr = spec.partition(":")
        try:
            obj = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"policy {spec!r}: cannot import it ({e})") from e
        policy = obj if isinstance(obj, torch.nn.Module) else obj()
        if not isinstance(policy, TensorDictModuleBase):
            raise ValueError(f"policy {spec!r}: not a TensorDictModule (got {type(policy).__name__})")
        return policy, True
    raise ValueError(f"policy {spec!r}: expected one of {BASELINES}, an option such as change_right/maintain, "
                     "a checkpoint .pt or module:attribute")


def checkpoint_policy(path: str, bank: ScenarioBank) -> tuple[TensorDictModuleBase, bool]:
    """The policy of a trainer checkpoint and whether it picks options (False: continuous control)."""
    from sadrl.modules.hierarchy import make_env
    from sadrl.modules.networks import make_continuous_actor, make_option_actor, make_q_network
    from sadrl.trainers.checkpoints import load_checkpoint

    state = load_checkpoint(path)
    config = yaml.safe_load(state["config"])
    network = config["network"]
    safety = bool(network.get("safety_features", False))
    motion = bool((config.get("env") or {}).get("neighbor_motion", False))
    observed = HighwayConfig(neighbor_motion=motion)  # the observation it was trained on
    if not config.get("hierarchy", True):
        from sadrl.envs.highway import HighwayEnv

        actor = make_continuous_actor(HighwayEnv(bank, batch_size=1, config=observed), tuple(network["hidden"]),
                                      safety_features=safety)
        actor.load_state_dict(state["actor"])
        actor.neighbor_motion = motion
        return actor, False
    env, _ = make_env(bank, batch_size=1, config=observed)
    if "qnet" in state:  # DQN, QR-DQN: greedy over the allowed options
        quantiles = int(network.get("quantiles", 1)) if state.get("algo") == "qrdqn" else 1
        policy = make_q_network(env, tuple(network["hidden"]), num_outputs_per_option=quantiles,
                                safety_features=safety)
        policy.load_state_dict(state["qnet"])
    else:
        policy = make_option_actor(env, tuple(network["hidden"]), safety_features=safety)
        policy.load_state_dict(state["actor"])
    # It decides as it was trained to (checkpoints from before options held decided at every step),
    # with the options and the shield it was trained with.
    policy.decision_period = float(config.get("options", {}).get("decision_period", 0.0))
    policy.option_config, policy.shield_config = trained_settings(config)
    policy.neighbor_motion = motion
    return policy, True


def trained_settings(config: dict):
    """The :class:`OptionConfig` and :class:`ShieldConfig` of a checkpoint's config (defaults where it has none)."""
    from sadrl.modules.options import OptionConfig
    from sadrl.modules.shield import ShieldConfig

    options = {k: tuple(v) if isinstance(v, list) else v for k, v in (config.get("options") or {}).items()}
    return OptionConfig(**options), ShieldConfig(**(config.get("shield") or {}))


def load_splits(folders: list[str], split: str) -> tuple[dict[str, ScenarioBank], dict[str, list[str]]]:
    """Each set folder's ``split`` as one bank (``"default"``: the embedded set), named ``SET/SPLIT``,
    and the kind of each of its scenarios (for :func:`evaluate_sets`)."""
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set, split_kinds

    banks, kinds = {}, {}
    for folder in folders:
        path = ensure_default_set() if folder == "default" else Path(folder)
        if not (path / split).is_dir() or not any(p.is_dir() for p in (path / split).iterdir()):
            raise FileNotFoundError(f"{path}: no split {split!r} with scenarios")
        name = f"{path.name}/{split}"
        banks[name], kinds[name] = load_set(path, split), split_kinds(path, split)
    return banks, kinds


def evaluate_sets(policies: list[str], banks: dict[str, ScenarioBank], stream=STDERR,
                  kinds: dict[str, list[str]] | None = None, batch_size: int = 4096,
                  config: HighwayConfig | None = None, device: torch.device | str | None = None) -> list[dict]:
    """One row per policy and set (per kind of scenario, where ``kinds`` gives them): scenarios, G in
    percent and the share of every reason.

    The option policies run together on each bank (:func:`~sadrl.evaluate.evaluate_policies`,
    ``batch_size`` rows of policies x scenarios at once), those trained with other options or
    another shield (a checkpoint's own, see :func:`load_policy`) in a batch of their own; a
    continuous-control checkpoint runs alone.
    ``kinds[name]``, where given, is the kind of each scenario of ``banks[name]`` in order (as
    :func:`~sadrl.scenarios.cache.split_kinds` lists them): its rows are named ``name/kind``.
    ``config`` is the environment's (e.g. ``HighwayConfig(compile=True)``); everything runs on
    ``device`` (default: CPU), the policies moved there.
    A progress bar of the episodes run goes to ``stream`` (None: none; see :func:`sadrl.io.progress_bar`).
    """
    kinds = kinds or {}
    results: dict[tuple[str, str], EvalResult] = {}
    total = len(policies) * sum(bank.batch_size[0] for bank in banks.values())
    with progress_bar(total, "evaluating", stream, unit="episode") as bar:
        for name, bank in banks.items():
            loaded = {spec: load_policy(spec, bank) for spec in policies}
            if device is not None:
                loaded = {spec: (policy.to(device), options) for spec, (policy, options) in loaded.items()}
            groups: dict[tuple, list[str]] = {}  # policies that run on the same options and shield run together
            for spec in (spec for spec in policies if loaded[spec][1]):
                policy = loaded[spec][0]
                key = (getattr(policy, "option_config", None), getattr(policy, "shield_config", None))
                groups.setdefault(key, []).append(spec)
            for (option_config, shield_config), specs in groups.items():
                bar.set_postfix_str(f"{', '.join(specs)} on {name}", refresh=False)
                together = evaluate_policies([loaded[spec][0] for spec in specs], bank, batch_size=batch_size,
                                             config=config, options=option_config, shield=shield_config,
                                             device=device, progress=bar.update)
                results.update({(spec, name): r for spec, r in zip(specs, together)})
            for spec in (spec for spec in policies if not loaded[spec][1]):
                bar.set_postfix_str(f"{spec} on {name}", refresh=False)
                results[spec, name] = evaluate(loaded[spec][0], bank, hierarchical=False, config=config,
                                               device=device, progress=bar.update)
    rows = []
    for spec in policies:
        for name in banks:
            result = results[spec, name]
            if name not in kinds:
                rows.append(_row(spec, name, result))
                continue
            of = kinds[name]
            for kind in dict.fromkeys(of):
                rows.append(_row(spec, f"{name}/{kind}", result.subset(torch.tensor([k == kind for k in of]))))
    return rows


def _row(spec: str, name: str, result: EvalResult) -> dict:
    return {"policy": spec, "set": name, "scenarios": result.episodes, "G_percent": 100.0 * result.goal_rate,
            **{r: s for r, s in result.shares.items()}, "collision_at_fault": result.at_fault_share}


#: Columns of the Markdown table after G: every reason, the at-fault part of the collisions after them.
COLUMNS = (*REASONS, "collision_at_fault")


def markdown_table(rows: list[dict]) -> str:
    head = "| policy | set | scenarios | G [%] | " + " | ".join(COLUMNS).replace("collision_at_fault", "at fault") + " |"
    lines = [head, "|---|---|---:|---:|" + "---:|" * len(COLUMNS)]
    for r in rows:
        lines.append(f"| {r['policy']} | {r['set']} | {r['scenarios']} | {r['G_percent']:.1f} | "
                     + " | ".join(f"{100 * r[k]:.1f} %" for k in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def write_report(rows: list[dict], out: str | Path) -> tuple[Path, Path]:
    """``OUT.md`` and ``OUT.csv``, atomically."""
    out = Path(out)
    return (atomic_write_text(out.with_suffix(".md"), markdown_table(rows)),
            atomic_write_text(out.with_suffix(".csv"), csv_text(rows)))
