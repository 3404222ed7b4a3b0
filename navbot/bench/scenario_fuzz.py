"""Scenario fuzz: broken variants of every shipped scenario must fail at load, cleanly.

Each variant of ``scenarios/*.toml`` breaks one rule (a type, a bound, a name, a time, the
file itself). Loading it must raise a ``ScenarioError`` that names the file: any other
exception is a traceback, and a variant that loads is a late failure (it would fail inside
a worker or mid-run, or ask for an absurd amount of work). Prints the counts.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

__all__ = ["mutants", "mutants_of", "check_one", "run", "add_arguments"]

# (name, key, value): replace (or add) a top-level key
_T = '{ x = { learner = "tabular", steps = 10, config = %s } }'
_COMMON = [
    ("seeds-zero", "seeds", "0"),
    ("seeds-negative", "seeds", "-1"),
    ("seeds-huge", "seeds", str(2**62)),
    ("seeds-float", "seeds", "1.5"),
    ("seeds-string", "seeds", '"3"'),
    ("seeds-bool", "seeds", "true"),
    ("seeds-empty", "seeds", "[]"),
    ("seeds-duplicate", "seeds", "[1, 1]"),
    ("seeds-negative-item", "seeds", "[0, -1]"),
    ("seeds-over-2**32", "seeds", f"[{2**40}]"),
    ("seeds-too-many", "seeds", "10001"),
    ("kind-unknown", "kind", '"poem"'),
    ("kind-int", "kind", "3"),
    ("name-int", "name", "5"),
    ("description-table", "description", "{ a = 1 }"),
    ("unknown-key", "bogus", "1"),
    ("learners-int", "learners", "5"),
    ("learners-empty", "learners", "{}"),
    ("learners-entry-int", "learners", "{ x = 5 }"),
    ("learner-unknown", "learners", '{ x = { learner = "nope" } }'),
    ("learner-name-int", "learners", "{ x = { learner = 3 } }"),
    ("expect-int", "expect", "5"),
    ("expect-label", "expect", "{ learner = { nobody = { success_above = 1 } } }"),
    ("claims-table", "claims", "{ a = 1 }"),
    ("claims-empty-entry", "claims", "[{}]"),
    ("quick-int", "quick", "5"),
    ("quick-seeds-huge", "quick", f"{{ seeds = {2**62} }}"),
    ("deep-nesting", "deep", "[" * 3000 + "]" * 3000),
]
_CURVE = [
    ("world-options-int", "world_options", "5"),
    ("world-options-bad", "world_options", '{ amplitude = "x" }'),
    ("world-unknown", "world", '"moon"'),
    ("eval-grid-huge", "eval_grid", "100000"),
    ("quick-eval-grid-huge", "quick", "{ eval_grid = 100000 }"),
    ("eval-grid-zero", "eval_grid", "0"),
    ("eval-cap-zero", "eval_cap", "0"),
    ("episode-cap-huge", "episode_cap", str(10**9)),
    ("level-negative", "level", "-1"),
    ("final-fraction-two", "final_fraction", "2.0"),
    ("final-fraction-nan", "final_fraction", "nan"),
    ("steps-zero", "steps", "0"),
    ("steps-huge", "steps", str(10**15)),
    ("episodes-negative", "episodes", "-5"),
    ("eval-every-string", "eval_every", '"often"'),
    ("schedule-int", "schedule", "5"),
    ("schedule-kind", "schedule", '{ kind = "wobble" }'),
    ("dense-eval-zero", "dense_eval", "{ after = 0, every = 1 }"),
    ("dense-eval-unknown", "dense_eval", "{ after = 1, every = 1, x = 2 }"),
    ("optimum-grid-small", "optimum", "{ grid = 5 }"),
    ("optimum-grid-huge", "optimum", "{ grid = 1000000 }"),
    ("optimum-amplitudes-empty", "optimum", "{ amplitudes = [] }"),
    ("optimum-amplitudes-negative", "optimum", "{ amplitudes = [-1.0] }"),
    ("stationary-int", "stationary_baseline", "1"),
    ("level-at-steps-zero", "level_at_steps", "0"),
    ("learner-config-int", "learners", _T % "5"),
    ("learner-config-key", "learners", _T % "{ z = 1 }"),
    ("learner-config-type", "learners", _T % '{ alpha = "a" }'),
    ("learner-config-range", "learners", _T % "{ alpha = 7.0 }"),
    ("learner-steps-float", "learners", '{ x = { learner = "tabular", steps = 1.5 } }'),
    ("sweep-int", "sweep", "5"),
    ("sweep-metric", "sweep", '{ metric = "best" }'),
]  # fmt: skip
_ARENA = [
    ("eval-goals-huge", "eval_goals", "100000"),
    ("eval-goals-zero", "eval_goals", "0"),
    ("eval-bots-huge", "eval_bots", "100000"),
    ("minutes-zero", "minutes", "0"),
    ("minutes-string", "minutes", '"long"'),
    ("eval-every-negative", "eval_every", "-1"),
    ("floor-success-two", "floor_success", "2"),
    ("floor-efficiency-half", "floor_efficiency", "0.5"),
    ("baselines-int", "baselines", "1"),
    ("world-int", "world", "5"),
    ("world-layout", "world", '{ layout = "nope" }'),
    ("world-unknown-key", "world", "{ nope = 1 }"),
    ("world-options-key", "world_options", "{}"),
    ("change-int", "change", "5"),
    ("change-door-name", "change", '{ at_minutes = 0.5, kind = "door", name = "no" }'),
    ("change-move-name", "change", '{ at_minutes = 1, kind = "move", name = "x", center = [1,1] }'),
    ("change-after-budget", "change", '{ at_minutes = 100000, kind = "door", name = "nope" }'),
    ("change-kind", "change", '{ at_minutes = 0.5, kind = "melt", name = "a" }'),
    ("change-no-name", "change", '{ at_minutes = 0.5, kind = "door" }'),
    ("change-time-negative", "change", '{ at_minutes = -1, kind = "door", name = "a" }'),
    ("learner-world-int", "learners", '{ x = { learner = "case-based", world = 5 } }'),
    ("learner-config-key", "learners", '{ x = { learner = "case-based", config = { z = 1 } } }'),
    ("learner-minutes-zero", "learners", '{ x = { learner = "case-based", minutes = 0 } }'),
]  # fmt: skip


def _top_level_end(text: str) -> int:
    m = re.search(r"^\s*\[", text, flags=re.M)
    return m.start() if m else len(text)


def _set_key(text: str, key: str, value: str) -> str:
    """``text`` with top-level ``key = value`` (the old value and a ``[key]`` table of the
    same name removed). New learners drop the assertions, which name the old labels."""
    end = _top_level_end(text)
    head, body = text[:end], text[end:]
    head = re.sub(rf'^{re.escape(key)}\s*=\s*"""[\s\S]*?"""\s*$\n?', "", head, flags=re.M)
    head = re.sub(rf"^{re.escape(key)}\s*=.*$\n?", "", head, flags=re.M)
    for k in [key] + (["expect", "claims", "quick"] if key == "learners" else []):
        body = _drop_table(body, k)
    return f"{key} = {value}\n" + head + body


def _drop_table(body: str, key: str) -> str:
    """Remove ``[key]``, ``[key.x]`` and ``[[key]]`` tables (header to the next header)."""
    out, skip = [], False
    for line in body.splitlines(keepends=True):
        m = re.match(r"^\s*\[\[?\s*([A-Za-z0-9_.\"-]+?)\s*\]\]?\s*$", line)
        if m:
            skip = m.group(1).split(".")[0] == key
        if not skip:
            out.append(line)
    return "".join(out)


def _kind_of(text: str) -> str:
    m = re.search(r'^kind\s*=\s*"([a-z]+)"', text[: _top_level_end(text)], flags=re.M)
    return m.group(1) if m else "curve"


def mutants_of(path: Path) -> Iterator[tuple[str, str]]:
    """(id, text) of every broken variant of one scenario file."""
    text = path.read_text()
    extra = _ARENA if _kind_of(text) == "arena" else _CURVE
    for name, key, value in _COMMON + extra:
        yield f"{path.stem}/{name}", _set_key(text, key, value)
    yield f"{path.stem}/not-utf8", text + "\n# \udcff\n"  # a byte 0xff
    yield f"{path.stem}/truncated", text[: len(text) // 2] + "\n[[["


def mutants(scenario_dir: str | Path) -> Iterator[tuple[str, str | None]]:
    """(id, text) of every broken variant; text None means "the path is a directory"."""
    for path in sorted(Path(scenario_dir).glob("*.toml")):
        yield from mutants_of(path)
    yield "directory", None


def check_one(tmp: Path, mid: str, text: str | None) -> str:
    """Load one variant: "rejected" (a ScenarioError naming the file), "accepted" (a late
    failure), or "traceback: ..." for any other exception."""
    from navbot.experiments.scenario import ScenarioError, load_scenario

    path = tmp / (mid.replace("/", "__") + ".toml")
    if text is None:
        path.mkdir(exist_ok=True)
    else:
        path.write_bytes(text.encode("utf-8", errors="surrogateescape"))
    try:
        load_scenario(path)
        load_scenario(path, quick=True)
    except ScenarioError as exc:
        msg = str(exc).replace(str(path), path.name)
        return f"rejected: {msg}" if str(path) in str(exc) else f"unnamed: {exc}"
    except Exception as exc:  # noqa: BLE001 - counting them is the point
        return f"traceback: {type(exc).__name__}: {exc}"[:300]
    return "accepted"


def add_arguments(p) -> None:
    p.add_argument("--scenarios", default="scenarios", help="folder of scenario files")
    p.add_argument("--verbose", action="store_true", help="print every variant's outcome")


def run(args) -> int:
    import tempfile

    counts: dict[str, int] = {}
    bad = []
    with tempfile.TemporaryDirectory() as tmp:
        for mid, text in mutants(args.scenarios):
            out = check_one(Path(tmp), mid, text)
            kind = out.split(":")[0]
            counts[kind] = counts.get(kind, 0) + 1
            if kind != "rejected" or args.verbose:
                bad.append(f"  {mid}: {out}")
    total = sum(counts.values())
    print(f"{total} broken scenario files: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    print("\n".join(bad))
    return 0 if counts.get("rejected", 0) == total else 1
