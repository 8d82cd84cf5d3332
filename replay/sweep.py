"""Parameter search over config fields with Optuna; each trial's units run on the batch executor.

The paper leaves the lambda weights and thresholds of Algorithm 1 open (its future work), so this
tunes them by the paper's own score. Choices fixed here:

* A search space is a TOML file mapping dotted config keys to ranges::

      "alg1.lambda_6" = {low = 1, high = 30, log = true}
      "alg1.theta" = {low = 20, high = 60}
      "alg1.K" = {low = 50, high = 200, step = 10}   # an int field: integer search
      "alg1.n0_columns" = {choices = ["all", "common"]}

  Int fields (``K``, ``lrf.d``) are searched as integers, float fields as floats. Both ends of
  every range are checked against the config's own validation before any trial runs.
* The study lives in ``DIR/study.db`` (SQLite), so a sweep resumes where it stopped: ``--trials N``
  is the total number of finished trials wanted, and only the missing ones run.
* Units are cached by config (``replay.batch``), so a trial that repeats a config costs nothing.
* Trial 0 is the base config (``--config``/``--set``, else the paper's values) when it lies in
  the space, so the search starts from, and never ends below, what it was asked to improve.
* Overfitting guard: ``--holdout F`` moves a seeded, deterministic share of the recordings out of
  the search; the best config (and, for reference, the defaults) is scored on them afterwards.
* The objective is mu over all search units (or the mean of a named per-run metric, e.g.
  ``share_correct``), maximised.
"""

from __future__ import annotations

import json
import logging
import math
import random
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replay.atomic import atomic_path, atomic_write_text
from replay.batch import (
    UNITS_DIR,
    Executor,
    Outcome,
    Recording,
    UnitFn,
    make_units,
    mu_of,
    open_batch,
    replay_unit,
    results_frame,
    run_units,
    write_results,
)
from replay.config import ReplayConfig, apply_overrides, read_toml, to_dict
from replay.errors import ConfigError, ReplayError

log = logging.getLogger("replay.sweep")

STUDY_FILE = "study.db"
STUDY_NAME = "replay-sweep"
BEST_CONFIG_FILE = "best_config.toml"
PLOT_FILE = "trials.png"
SWEEP_FILE = "sweep.json"
_SPEC_KEYS = {"low", "high", "log", "step", "choices"}


# --------------------------------------------------------------------------- search space


@dataclass(frozen=True)
class Param:
    """One searched config field."""

    key: str  # dotted, e.g. "alg1.lambda_6"
    kind: str  # "float" | "int" | "categorical"
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: Any) -> Any:
        if self.kind == "categorical":
            return trial.suggest_categorical(self.key, list(self.choices))
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low or 0), int(self.high or 0),
                                     step=int(self.step or 1), log=self.log)
        return trial.suggest_float(self.key, float(self.low or 0.0), float(self.high or 0.0),
                                   step=self.step, log=self.log)


def _lookup(data: Mapping[str, Any], key: str) -> Any:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise KeyError(key)
        node = node[part]
    return node


def _override(key: str, value: Any) -> str:
    return f"{key}={json.dumps(value)}"


def load_space(path: str | Path, base: ReplayConfig) -> list[Param]:
    """Read and validate a search space TOML against ``base``'s fields.

    Raises:
        ConfigError: naming the file and the offending key (unknown field, bad range, bad type).
    """
    p = Path(path)
    data = read_toml(p, what="search space")
    flat = _flatten_space(data)
    if not flat:
        raise ConfigError("the search space is empty (expected e.g. "
                          "\"alg1.theta\" = {low = 20, high = 60})", path=p)
    current = to_dict(base)
    params = []
    for key, spec in flat.items():
        try:
            params.append(_param(key, spec, current, base))
        except ConfigError as err:
            raise ConfigError(f"{key}: {err.reason}", path=p) from err
    return params


def _flatten_space(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted keys, whether written quoted (``"alg1.theta"``) or as nested tables."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping) and not (set(v) & _SPEC_KEYS):
            out.update(_flatten_space(v, key))
        else:
            out[key] = v
    return out


def _param(key: str, spec: Any, current: Mapping[str, Any], base: ReplayConfig) -> Param:
    if not isinstance(spec, Mapping):
        raise ConfigError("expected a table such as {low = 1, high = 30} or {choices = [...]}")
    unknown = sorted(set(spec) - _SPEC_KEYS)
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]!r} (valid: {', '.join(sorted(_SPEC_KEYS))})")
    try:
        value = _lookup(current, key)
    except KeyError:
        raise ConfigError("not a config field (e.g. alg1.theta, alg1.lambda_6, alg1.lrf.d, "
                          "alg1.K)") from None
    if isinstance(value, Mapping):
        raise ConfigError("is a section, not a field")
    if "choices" in spec:
        if set(spec) - {"choices"}:
            raise ConfigError("choices cannot be combined with low/high/log/step")
        choices = spec["choices"]
        if not isinstance(choices, list) or not choices:
            raise ConfigError("choices must be a non-empty list")
        for c in choices:
            _check_value(base, key, c)
        return Param(key, "categorical", choices=tuple(choices))
    if "low" not in spec or "high" not in spec:
        raise ConfigError("needs both low and high (or choices)")
    low, high = spec["low"], spec["high"]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (low, high)):
        raise ConfigError("low and high must be numbers")
    if not low < high:
        raise ConfigError(f"low ({low}) must be below high ({high})")
    log_ = spec.get("log", False)
    if not isinstance(log_, bool):
        raise ConfigError("log must be true or false")
    if log_ and low <= 0:
        raise ConfigError("a log range needs low > 0")
    step = spec.get("step")
    if step is not None and (isinstance(step, bool) or not isinstance(step, int | float)
                             or step <= 0):
        raise ConfigError("step must be a positive number")
    if step is not None and log_:
        raise ConfigError("step and log cannot be combined")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"is not numeric (current value {value!r}); use choices = [...]")
    kind = "int" if isinstance(value, int) else "float"
    if kind == "int" and not all(float(v).is_integer() for v in (low, high, step or 1)):
        raise ConfigError("is an integer field: low, high and step must be integers")
    for v in (low, high):
        _check_value(base, key, int(v) if kind == "int" else float(v))
    return Param(key, kind, float(low), float(high), log_, None if step is None else float(step))


def _check_value(base: ReplayConfig, key: str, value: Any) -> None:
    try:
        apply_overrides(base, [_override(key, value)])
    except ConfigError as err:
        raise ConfigError(f"value {value!r} is not valid: {err.reason}") from err


# --------------------------------------------------------------------------- config output


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v) if not (isinstance(v, float) and not math.isfinite(v)) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def to_toml(data: Mapping[str, Any], header: str = "") -> str:
    """A config mapping as TOML (``None`` fields are left out: they are the defaults)."""
    lines = [f"# {line}" for line in header.splitlines()]

    def table(prefix: str, node: Mapping[str, Any]) -> None:
        scalars = [(k, v) for k, v in node.items() if v is not None and not isinstance(v, Mapping)]
        if prefix and scalars:
            lines.append(f"\n[{prefix}]")
        for k, v in scalars:
            lines.append(f"{k} = {_toml_value(v)}")
        for k, v in node.items():
            if isinstance(v, Mapping):
                table(f"{prefix}.{k}" if prefix else k, v)

    table("", data)
    return "\n".join(lines).strip() + "\n"


# --------------------------------------------------------------------------- splitting, scoring


def split_holdout(recordings: Sequence[Recording], fraction: float, *, seed: int = 0
                  ) -> tuple[list[Recording], list[Recording]]:
    """A deterministic (search, holdout) split: shuffled by ``seed`` over recordings sorted by hash.

    At least one recording stays in the search; a positive fraction holds out at least one.
    """
    if not 0 <= fraction < 1:
        raise ConfigError(f"--holdout {fraction}: expected a fraction in [0, 1)")
    ordered = sorted(recordings, key=lambda r: (r.sha256, str(r.path)))
    if fraction == 0 or len(ordered) < 2:
        if fraction > 0:
            log.warning("--holdout needs at least 2 recordings: no holdout")
        return ordered, []
    random.Random(seed).shuffle(ordered)
    n_hold = min(len(ordered) - 1, max(1, round(fraction * len(ordered))))
    return sorted(ordered[n_hold:], key=lambda r: str(r.path)), \
        sorted(ordered[:n_hold], key=lambda r: str(r.path))


def objective_value(rows: Sequence[Mapping[str, Any]], objective: str) -> float:
    """mu over ``rows``, or the mean of the per-run column ``objective`` (NaN rows left out)."""
    if objective == "mu":
        return mu_of(rows)
    values = []
    for r in rows:
        if objective not in r:
            raise ConfigError(f"--objective {objective!r}: not a per-run metric "
                              f"(e.g. mu, share_correct, precision_0_5m)")
        v = r[objective]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"--objective {objective!r}: not numeric ({v!r})")
        if math.isfinite(v):
            values.append(float(v))
    return sum(values) / len(values) if values else math.nan


# --------------------------------------------------------------------------- the sweep


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep."""

    out_dir: Path
    best_params: dict[str, Any]
    best_config: ReplayConfig
    search_value: float
    holdout_value: float | None
    holdout_default_value: float | None
    trials: int
    objective: str
    best_config_path: Path
    plot_path: Path
    summary_path: Path


def _rows(outcomes: Sequence[Outcome]) -> list[dict[str, Any]]:
    errors = [o.error for o in outcomes if o.error]
    if errors:
        raise ReplayError(f"{len(errors)} unit(s) failed; first: {errors[0]}")
    return [dict(o.row or {}) for o in outcomes]


def run_sweep(paths: Sequence[str | Path], space: str | Path, base: ReplayConfig, *,
              out_dir: str | Path, trials: int, executor: Executor, tracker: str = "alg1",
              objective: str = "mu", holdout: float = 0.0, seed: int = 0,
              unit_fn: UnitFn = replay_unit,
              on_trial: Callable[[int, float, float], None] | None = None,
              on_outcome: Callable[[Outcome], None] | None = None) -> SweepResult:
    """Search ``space`` for ``trials`` trials (in total, resuming ``DIR/study.db``); write the best.

    ``on_trial(number, value, best)`` is called after each trial.
    """
    import optuna

    if trials < 1:
        raise ConfigError(f"--trials {trials}: expected at least 1")
    out = Path(out_dir)
    base.tracker(tracker)
    params = load_space(space, base)
    recordings = open_batch(paths, out)
    search, held = split_holdout(recordings, holdout, seed=seed)
    units_dir = out / UNITS_DIR

    def evaluate(cfg: ReplayConfig, recs: Sequence[Recording]) -> tuple[float, list[Outcome]]:
        units = make_units(recs, [tracker], cfg, units_dir)
        outcomes = run_units(units, executor, unit_fn=unit_fn, on_outcome=on_outcome)
        return objective_value(_rows(outcomes), objective), outcomes

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(f"sqlite:///{(out / STUDY_FILE).resolve()}")
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, direction="maximize",
                                sampler=optuna.samplers.TPESampler(seed=seed),
                                load_if_exists=True)
    _check_study(study, params, objective)
    if not study.trials:
        _enqueue_base(study, params, base)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    for _ in range(max(0, trials - len(done))):
        trial = study.ask()
        values = {p.key: p.suggest(trial) for p in params}
        cfg = apply_overrides(base, [_override(k, v) for k, v in values.items()])
        value, _ = evaluate(cfg, search)
        trial.set_user_attr("objective", objective)
        # NaN (e.g. no scored run) is a failed trial in Optuna: record it, never crash the study
        study.tell(trial, value if math.isfinite(value) else None,
                   state=None if math.isfinite(value) else optuna.trial.TrialState.FAIL)
        if on_trial is not None:
            best = study.best_value if _has_complete(study) else math.nan
            on_trial(trial.number, value, best)
    if not _has_complete(study):
        raise ReplayError(f"no trial gave a finite {objective} (are the recordings scored?)")
    best_params = dict(study.best_trial.params)
    best_cfg = apply_overrides(base, [_override(k, v) for k, v in best_params.items()])
    search_value, _ = evaluate(best_cfg, search)
    holdout_value = holdout_default = None
    outcomes_best: list[Outcome] = []
    if held:
        holdout_value, outcomes_best = evaluate(best_cfg, held)
        holdout_default, _ = evaluate(base, held)
    summary = {
        "objective": objective, "tracker": tracker, "trials": len(study.trials),
        "best_trial": study.best_trial.number, "best_params": best_params,
        "search_value": search_value, "holdout_value": holdout_value,
        "holdout_default_value": holdout_default, "holdout_fraction": holdout, "seed": seed,
        "search_recordings": [str(r.path) for r in search],
        "holdout_recordings": [str(r.path) for r in held],
    }
    header = (f"Best of {len(study.trials)} trials ({tracker}, {objective}): "
              f"search {search_value:.4f}"
              + (f", holdout {holdout_value:.4f}" if holdout_value is not None else "")
              + f"\nLoad with: replay batch ... --config {BEST_CONFIG_FILE}")
    best_path = out / BEST_CONFIG_FILE
    atomic_write_text(best_path, to_toml(to_dict(best_cfg), header))
    plot_path = plot_trials(study, out / PLOT_FILE, objective)
    summary_path = out / SWEEP_FILE
    atomic_write_text(summary_path, json.dumps(summary, indent=2, default=str))
    if outcomes_best:
        write_results(results_frame(outcomes_best, out), out / "holdout_results.parquet",
                      best_cfg, {r.name: r.sha256 for r in held})
    return SweepResult(out, best_params, best_cfg, search_value, holdout_value, holdout_default,
                       len(study.trials), objective, best_path, plot_path, summary_path)


def _enqueue_base(study: Any, params: Sequence[Param], base: ReplayConfig) -> None:
    """Make the base config trial 0 when it lies in the space, so the best is never worse on
    the search recordings than what the sweep started from."""
    current = to_dict(base)
    values = {p.key: _lookup(current, p.key) for p in params}
    for p in params:
        v = values[p.key]
        if p.kind == "categorical":
            if v not in p.choices:
                return
        elif not (p.low is not None and p.high is not None and p.low <= v <= p.high):
            return
    study.enqueue_trial(values)


def _has_complete(study: Any) -> bool:
    import optuna

    return any(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)


def _check_study(study: Any, params: Sequence[Param], objective: str) -> None:
    """Refuse to resume a study with a different space or objective (its trials would mislead)."""
    keys = sorted(p.key for p in params)
    old_keys = study.user_attrs.get("space")
    old_objective = study.user_attrs.get("objective")
    if old_keys is None:
        study.set_user_attr("space", keys)
        study.set_user_attr("objective", objective)
        return
    if old_keys != keys or old_objective != objective:
        raise ConfigError(
            f"{STUDY_FILE} holds a study over {old_keys} by {old_objective}; this sweep searches "
            f"{keys} by {objective}: use another --out folder")


def plot_trials(study: Any, path: Path, objective: str) -> Path:
    """Objective per trial and the best so far, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna
    from matplotlib.ticker import MaxNLocator

    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    nums = [t.number for t in done]
    vals = [float(t.value) for t in done]
    best: list[float] = []
    for v in vals:
        best.append(max(v, best[-1]) if best else v)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(nums, vals, "o", color="tab:blue", label=f"{objective} per trial")
    ax.step(nums, best, where="post", color="tab:red", label="best so far")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel(objective)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
