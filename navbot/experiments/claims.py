"""The claims table: each claim of the paper, the paper's figure, ours, and whether it holds.

Rendered in Markdown from run folders' ``summary.json`` (written by ``navbot run``). A
claim is declared in its scenario file (``[[claims]]``: text, figure, paper, value,
holds_if); a bound on another scenario (``"fig3b-drift:case-based"``) is looked up in the
latest finished run of that scenario under the same runs root.

    python -m navbot.experiments.claims runs/fig2-2026... runs/fig3a-reversal-2026...
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from navbot.experiments.runner import evaluate_check, metric_value
from navbot.experiments.scenario import Check

__all__ = ["load_summary", "latest_run", "claim_rows", "render_claims", "write_claims"]

QUICK_VERDICT = "not judged: quick budget"
QUICK_NOTE = (
    "Quick run: its budgets are for a smoke test, too small to judge the paper's claims, "
    "so none is judged (the Test column shows what the quick run gave). Run the scenario "
    "without --quick to judge them."
)


def load_summary(run_dir: str | Path) -> dict:
    path = Path(run_dir) / "summary.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{run_dir}: no summary.json (not a navbot run folder)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: unreadable JSON ({exc})") from None


def latest_run(root: str | Path, scenario: str, quick: bool | None = None) -> dict | None:
    """The newest finished run of ``scenario`` under ``root`` (full runs preferred)."""
    found = []
    for p in Path(root).glob("*/summary.json"):
        try:
            s = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        sc = s.get("scenario", {})
        if sc.get("name") != scenario or s.get("status") != "done":
            continue
        if quick is not None and sc.get("quick") != quick:
            continue
        found.append((not sc.get("quick", False), s.get("finished", ""), s))
    return max(found, key=lambda t: (t[0], t[1]))[2] if found else None


def _fmt(v) -> str:
    if v is None:
        return "never"
    return f"{v:.3g}" if abs(v) < 10 else f"{v:.1f}" if abs(v) < 1000 else f"{v:,.0f}"


def claim_rows(summary: dict, root: str | Path | None = None) -> list[dict]:
    """One row per claim of one run: figure, claim, paper, ours, holds."""
    quick = summary.get("scenario", {}).get("quick", False)

    def other(name: str) -> dict | None:
        return latest_run(root, name, quick=quick) if root is not None else None

    rows = []
    for c in summary.get("claims", []):
        label, _, metric = c["value"].rpartition(".")
        m = summary.get("metrics", {}).get(label, {}).get(metric) or {}
        ours = _fmt(metric_value(summary, label, metric))
        if m.get("n", 0) > 1 and m.get("min") is not None:
            ours += f" ({_fmt(m['min'])}-{_fmt(m['max'])}, {m['n']} seeds)"
        results = [evaluate_check(Check(**ch), summary, other) for ch in c["checks"]]
        if quick:
            holds = QUICK_VERDICT
        elif any(r["ok"] is None for r in results):
            holds = "n/a"
        else:
            holds = "yes" if all(r["ok"] for r in results) else "**no**"
        detail = "; ".join(
            f"{r['check']}: {_fmt(r['value'])} vs {_fmt(r['bound'])}" for r in results
        )
        rows.append(
            {
                "figure": c.get("figure", ""),
                "claim": c["text"],
                "paper": c.get("paper", ""),
                "ours": f"{label} {metric}: {ours}",
                "holds": holds,
                "detail": detail,
                "run": summary.get("run_dir", ""),
            }
        )
    return rows


def render_claims(run_dirs: list[str | Path], root: str | Path | None = None) -> str:
    """A Markdown table of the claims of every given run folder (a note first if quick)."""
    summaries = [load_summary(d) for d in run_dirs]
    lines = []
    if any(s.get("scenario", {}).get("quick") for s in summaries):
        lines += [QUICK_NOTE, ""]
    lines += [
        "| Figure | Claim | Paper | Ours (median over seeds, min-max) | Holds | Test |",
        "|---|---|---|---|---|---|",
    ]
    for d, s in zip(run_dirs, summaries):
        s.setdefault("run_dir", str(d))
        tag = " (quick)" if s.get("scenario", {}).get("quick") else ""
        for r in claim_rows(s, root if root is not None else Path(d).parent):
            lines.append(
                f"| {r['figure']}{tag} | {r['claim']} | {r['paper']} | {r['ours']} | {r['holds']} "
                f"| {r['detail']} |"
            )
    return "\n".join(lines) + "\n"


def write_claims(run_dir: str | Path, root: str | Path | None = None) -> Path:
    """Write the run's claims table as ``claims.md`` next to its ``summary.json``."""
    from navbot.io import atomic_write_bytes

    run_dir = Path(run_dir)
    s = load_summary(run_dir)
    sc = s.get("scenario", {})
    title = f"# Claims: {sc.get('name', run_dir.name)}{' (quick)' if sc.get('quick') else ''}"
    seeds = sc.get("seeds")
    where = f"Run folder `{run_dir}`" + (f", seeds {seeds}" if seeds else "") + "."
    path = run_dir / "claims.md"
    text = f"{title}\n\n{where}\n\n{render_claims([run_dir], root)}"
    atomic_write_bytes(path, text.encode())
    return path


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m navbot.experiments.claims RUN_DIR [RUN_DIR ...]", file=sys.stderr)
        return 2
    print(render_claims(args), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
