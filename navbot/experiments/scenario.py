"""Scenario files: a whole experiment, declared in TOML (``scenarios/*.toml``).

The loader checks every field and names the file, the field and the expected form::

    scenarios/x.toml: learners.case-based.config.tau_s: expected a number, got "abc"

Unknown keys are errors. A scenario has an experiment ``kind`` (default ``"curve"``, the
Mountain-Car learning curve); each kind is an ``ExperimentKind`` in ``KINDS`` (name ->
``"module:attribute"``, imported lazily) that parses its own keys, lists its tasks, runs
one task and writes the run folder. Keys common to every kind:

- ``name``, ``description``: strings (name defaults to the file stem);
- ``kind``: the experiment kind;
- ``[quick]``: overrides of any other key for ``--quick`` (budgets, seeds, ...), deep-merged;
- ``[expect]`` / ``[quick.expect]``: assertions on the outcome, full and quick mode;
- ``[[claims]]``: the paper's claims this scenario tests, rendered by ``navbot.experiments.claims``.

Assertions (``expect`` tables and each claim's ``holds_if``) read
``learner.<label>.<metric>_below = <bound>`` or ``..._above``: the bound is a number, or
``"<other label>"`` / ``"<other label>*<factor>"`` (that learner's same metric), or, in claims
only, ``"<scenario>:<label>[*factor]"`` (the same metric in another scenario's latest run).
The metric value is the median over seeds.
"""

from __future__ import annotations

import copy
import json
import re
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from navbot.config import ConfigError, check, setting
from navbot.experiments.checks import _REF, Check
from navbot.experiments.kinds import KINDS, RunKind, execute_task, get_kind

__all__ = [
    "Scenario",
    "ScenarioError",
    "MissingLearnerError",
    "Check",
    "KINDS",
    "ExperimentKind",
    "load_scenario",
    "get_kind",
    "execute_task",
]


class ScenarioError(ValueError):
    """A malformed scenario file; the message names file, field and expected form."""


class MissingLearnerError(ScenarioError):
    """The scenario names a learner that is not (yet) in the registry."""


def _show(value: Any) -> str:
    try:
        return json.dumps(value)
    except (TypeError, ValueError):
        return repr(value)


#: the most runs per learner a scenario may ask for
MAX_SEEDS = 10_000


class Ctx:
    """Error reporting for one file; fields that came from ``[quick]`` are named so."""

    def __init__(self, path: str, quick_table: dict | None = None):
        self.path = path
        self.quick_table = quick_table or {}

    def name(self, dotted: str) -> str:
        node: Any = self.quick_table
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return dotted
            node = node[part]
        return f"quick.{dotted}"

    def fail(self, dotted: str, expected: str, got: Any = None, show_got: bool = True):
        msg = f"{self.path}: {self.name(dotted)}: expected {expected}"
        if show_got:
            msg += f", got {_show(got)}"
        raise ScenarioError(msg)

    def read(self, cls: type, table: Any, where: str):
        """``navbot.config.read`` with this file's naming (``quick.`` fields, the path)."""
        from navbot.config import ConfigError, read

        try:
            return read(cls, table, where)
        except ConfigError as exc:
            raise ScenarioError(f"{self.path}: {self.name(exc.field)}: {exc.detail}") from None

    def seeds(self, raw: dict) -> list[int]:
        """``seeds``: a count (0 .. n-1) or an array of distinct seeds; bounded, so that a
        typo cannot ask for 2**62 runs."""
        v = raw.get("seeds", 1)
        form = f"an integer count in [1, {MAX_SEEDS}] or an array of distinct integers >= 0"
        if isinstance(v, list):
            ok = 0 < len(v) <= MAX_SEEDS and all(
                isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**32 for s in v
            )
            if not ok:
                self.fail("seeds", form + " (below 2**32)", v)
            if len(set(v)) != len(v):
                self.fail("seeds", "distinct seeds", v)
            return list(v)
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_SEEDS:
            self.fail("seeds", form, v)
        return list(range(v))

    # -- typed getters -----------------------------------------------------------------
    def table(self, d: dict, key: str, where: str, allowed: set[str] | None, default=None) -> dict:
        """A sub-table with keys from ``allowed`` (None: any string keys)."""
        v = d.get(key, default if default is not None else {})
        if not isinstance(v, dict):
            self.fail(_j(where, key), "a table", v)
        if allowed is not None:
            self.only(v, _j(where, key), allowed)
        return v

    def only(self, d: dict, where: str, allowed: set[str]) -> None:
        unknown = sorted(set(d) - allowed)
        if unknown:
            self.fail(
                _j(where, unknown[0]),
                f"one of the keys {sorted(allowed)} (unknown key)",
                show_got=False,
            )


def _j(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


# -- assertions ---------------------------------------------------------------------------
def parse_checks(
    ctx: Ctx, table: Any, where: str, labels: set[str], metrics: set[str], cross: bool
) -> list[Check]:
    if not isinstance(table, dict):
        ctx.fail(where, "a table like learner.<label>.<metric>_below = <number>", table)
    ctx.only(table, where, {"learner"})
    learners = table.get("learner", {})
    if not isinstance(learners, dict):
        ctx.fail(f"{where}.learner", "a table of learner labels", learners)
    out = []
    for label, items in learners.items():
        w = f"{where}.learner.{label}"
        if label not in labels:
            ctx.fail(w, f"a learner label of this scenario, one of {sorted(labels)}", label)
        if not isinstance(items, dict):
            ctx.fail(w, "a table of <metric>_below / <metric>_above bounds", items)
        for key, val in items.items():
            m = re.match(r"^(?P<metric>.+)_(?P<op>below|above)$", key)
            if not m or m["metric"] not in metrics:
                ctx.fail(
                    f"{w}.{key}",
                    f"<metric>_below or <metric>_above with a metric in {sorted(metrics)}",
                    show_got=False,
                )
            if isinstance(val, bool) or not isinstance(val, int | float | str):
                ctx.fail(f"{w}.{key}", 'a number or "<label>[*factor]"', val)
            if isinstance(val, str):
                r = _REF.match(val)
                ok = r is not None and (cross or r["scn"] is None)
                if ok and r["scn"] is None and r["label"] not in labels:
                    ok = False
                factor = 1.0
                if ok and r["f"] is not None:
                    try:
                        factor = float(r["f"])
                    except ValueError:
                        ok = False
                if not ok:
                    form = '"<label>[*factor]"' + (' or "<scenario>:<label>"' if cross else "")
                    ctx.fail(f"{w}.{key}", f"a number or {form} with a known label", val)
                out.append(Check(label, m["metric"], m["op"], None, r["label"], r["scn"], factor))
            else:
                out.append(Check(label, m["metric"], m["op"], float(val)))
    return out


#: what a kind of experiment provides to the loader and the harness
ExperimentKind = RunKind


# -- navbot sweep's table ------------------------------------------------------------
#: metric name -> what it measures (all: lower is better)
SWEEP_METRICS = {
    "auc": "time-averaged greedy mean steps (area under the curve / its length)",
    "final": "greedy mean steps over the last final_fraction of the run",
    "steps_to_level": "first learning step with greedy mean steps <= level",
}


@dataclass(frozen=True)
class SweepSettings:
    """How a sweep ranks its configurations (the scenario's ``[sweep]`` table)."""

    metric: str = setting("auc", choices=tuple(SWEEP_METRICS))
    """ranking metric, one of SWEEP_METRICS (median over seeds, lower is better)"""
    level: float | None = setting(None, lo=0, lo_open=True)
    """level of "steps_to_level" in greedy mean steps (None: the scenario's ``level``)"""

    def __post_init__(self) -> None:
        try:
            check(self, "sweep")
        except ConfigError as exc:
            raise ValueError(f"sweep {exc.field.removeprefix('sweep.')} {exc.detail}") from None


# -- the scenario -------------------------------------------------------------------------
#: "sweep" belongs to ``navbot sweep`` (navbot/experiments/sweep.py); ``navbot run`` ignores it
COMMON_KEYS = {"name", "description", "kind", "quick", "expect", "claims", "sweep"}
CLAIM_KEYS = {"text", "figure", "paper", "value", "holds_if"}


@dataclass(frozen=True)
class Head:
    """A scenario file's own keys besides its kind's (and its tables)."""

    kind: str = setting("curve", choices=tuple(sorted(KINDS)))
    """the experiment kind, a name of ``navbot.experiments.kinds.KINDS``"""
    name: str | None = None
    """the run's name (None: the file's stem)"""
    description: str = ""
    """what the scenario shows"""


@dataclass(frozen=True)
class ClaimText:
    """A ``[[claims]]`` table's strings (``holds_if`` is parsed as checks)."""

    text: str
    """the claim, as the README states it"""
    figure: str = ""
    """the figure it belongs to"""
    paper: str = ""
    """what the paper reports"""
    value: str | None = None
    """the "<label>.<metric>" the claims table shows (None: the first check's)"""


@dataclass
class Scenario:
    """A validated scenario in one mode (full or quick)."""

    path: str
    name: str
    kind: str
    quick: bool
    description: str
    spec: dict
    """the kind's validated settings (plain data)"""
    labels: list[str]
    """learner labels, in file order"""
    expect: list[Check] = field(default_factory=list)
    claims: list[dict] = field(default_factory=list)
    """each: text, figure, paper, value ("label.metric"), checks (list[Check])"""

    def to_dict(self) -> dict:
        return {
            "path": self.path,
            "name": self.name,
            "kind": self.kind,
            "quick": self.quick,
            "description": self.description,
            "spec": self.spec,
            "labels": self.labels,
            "expect": [c.describe() for c in self.expect],
        }


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _parse_mode(raw: dict, path: str, quick: bool) -> Scenario:
    quick_table = raw.get("quick", {})
    ctx = Ctx(path, quick_table if quick else None)
    if not isinstance(quick_table, dict):
        Ctx(path).fail("quick", "a table of overrides", quick_table)
    body = {k: v for k, v in raw.items() if k not in COMMON_KEYS}
    if quick:
        body = _merge(body, {k: v for k, v in quick_table.items() if k != "expect"})
    if "sweep" in raw:  # navbot sweep's table: checked with the file, not when a sweep starts
        Ctx(path).read(SweepSettings, raw["sweep"], "sweep")
    head = Ctx(path).read(
        Head, {k: raw[k] for k in ("kind", "name", "description") if k in raw}, ""
    )
    kind_name = head.kind
    kind = get_kind(kind_name)
    spec, labels = kind.parse(body, ctx)
    name = Path(path).stem if head.name is None else head.name
    description = head.description
    metrics = set(kind.metrics)
    exp_raw = quick_table.get("expect", {}) if quick else raw.get("expect", {})
    expect = parse_checks(
        ctx, exp_raw, "quick.expect" if quick else "expect", set(labels), metrics, cross=False
    )
    claims_raw = raw.get("claims", [])
    if not isinstance(claims_raw, list):
        Ctx(path).fail("claims", "an array of tables ([[claims]])", claims_raw)
    claims = []
    for i, c in enumerate(claims_raw):
        w = f"claims[{i}]"
        if not isinstance(c, dict):
            Ctx(path).fail(w, "a table", c)
        Ctx(path).only(c, w, CLAIM_KEYS)
        strings = Ctx(path).read(ClaimText, {k: v for k, v in c.items() if k != "holds_if"}, w)
        checks = parse_checks(
            Ctx(path), c.get("holds_if", {}), f"{w}.holds_if", set(labels), metrics, True
        )
        if not checks:
            Ctx(path).fail(f"{w}.holds_if", "at least one bound", show_got=False)
        value = strings.value
        if value is None:
            value = f"{checks[0].label}.{checks[0].metric}"
        lab, _, met = value.rpartition(".")
        if lab not in labels or met not in metrics:
            Ctx(path).fail(f"{w}.value", '"<label>.<metric>" of this scenario', value)
        claims.append(
            {
                "text": strings.text,
                "figure": strings.figure,
                "paper": strings.paper,
                "value": value,
                "checks": checks,
            }
        )
    return Scenario(path, name, kind_name, quick, description, spec, labels, expect, claims)


def read_toml(path: Path) -> dict:
    """The TOML table of ``path``; any reading or parsing problem is a ScenarioError."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: expected a scenario file, got a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read the file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError(f"{path}: not valid TOML (nested too deeply)") from None


def load_scenario(path: str | Path, quick: bool = False, seeds: int | None = None) -> Scenario:
    """Read and validate a scenario file (both modes are checked); return the chosen mode.

    ``seeds`` overrides the scenario's seeds with ``0 .. seeds-1``.
    """
    path = Path(path)
    shown = str(path)
    raw = read_toml(path)
    if seeds is not None:
        if not isinstance(seeds, int) or seeds < 1:
            raise ScenarioError(f"--seeds: expected an integer >= 1, got {seeds!r}")
        raw["seeds"] = seeds
        if isinstance(raw.get("quick"), dict):
            raw["quick"].pop("seeds", None)
    other = _parse_mode(raw, shown, not quick)  # noqa: F841  (validated, not returned)
    return _parse_mode(raw, shown, quick)


# -- learner configs ----------------------------------------------------------------------
def check_config(ctx: Ctx, cfg_cls: type, config: Any, where: str, learner: str) -> dict:
    """Type-check a learner config table against its dataclass, then build it once so the
    dataclass's own range checks run; returns the plain dict."""
    import dataclasses

    from navbot.config import ConfigError, check_value, config_from_dict

    if not isinstance(config, dict):
        ctx.fail(where, "a table of config values", config)
    fields = {f.name: f for f in dataclasses.fields(cfg_cls)}
    ctx.only(config, where, set(fields))
    hints = typing.get_type_hints(cfg_cls)
    for key, val in config.items():
        try:
            check_value(hints.get(key), dict(fields[key].metadata), val, f"{where}.{key}")
        except ConfigError as exc:
            raise ScenarioError(f"{ctx.path}: {ctx.name(exc.field)}: {exc.detail}") from None
    try:
        config_from_dict(cfg_cls, config, where=f"{learner} config")
    except ValueError as exc:
        ctx.fail(where, f"valid {learner} settings ({exc})", show_got=False)
    return dict(config)
