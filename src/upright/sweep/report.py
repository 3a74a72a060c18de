"""What ``upright sweep`` prints: the plan before, the per-cell table and the failures' re-run commands after."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from upright.sweep.plan import Plan
from upright.sweep.profile import load_profile, profile_names
from upright.sweep.push_table import format_table

MAX_COMMANDS = 10


def print_profiles() -> None:
    for name in profile_names():
        print(f"{name:6s} {load_profile(name).description}")


def print_start(plan: Plan, todo: int, out: Path, where: str) -> None:
    total = len(plan.trials)
    grid = " x ".join(f"{a.key} ({len(a.values)})" for a in plan.axes) or "no grid"
    profile = f"profile {plan.profile.name}" if plan.profile else "no randomization"
    done = f", {total - todo} already in {out}" if todo < total else ""
    print(f"sweep {plan.base.name}: {grid}, {plan.spec.trials} per cell, {profile}: {total} trials{done}")
    print(f"  running {todo} on {where}")


def _rate(s: dict[str, Any]) -> str:
    if not s["run"]:
        return "-"
    lo, hi = s["wilson95"]
    return f"{100 * s['success_rate']:5.1f}% [{100 * lo:.0f}-{100 * hi:.0f}]"


def _categories(s: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in s["categories"].items()) or "-"


def print_report(result: Any) -> None:
    """The table of cells (when there is a grid), the overall line, the failures' commands, the files."""
    summary = result.summary
    keys = [g["key"] for g in summary["grid"]]
    if keys:
        head = "  ".join(f"{k:>14s}" for k in keys)
        print(f"  {head}  {'run':>4s} {'ref.':>4s} {'ok':>4s}  {'success [95 %]':18s} failures")
        for cell in summary["cells"]:
            vals = "  ".join(f"{v:>14.4g}" for v in cell["values"])
            print(
                f"  {vals}  {cell['run']:4d} {cell['refused']:4d} {cell['successes']:4d}  "
                f"{_rate(cell):18s} {_categories(cell)}"
            )
    o = summary["overall"]
    settled = "" if o["settled_median"] is None else f", settled median {o['settled_median']:.2f} s"
    print(
        f"  overall: {o['successes']}/{o['run']} stood up, {_rate(o).strip()}; {o['refused']} refused"
        f"{settled}; failures: {_categories(o)}; by HoST's rule {o.get('host_rule_successes', 0)}/{o['run']}"
    )
    if summary.get("push_recovery") is not None:
        for line in format_table(summary["push_recovery"]):
            print(line)
    failures = [r for r in result.rows if r["status"] == "failure"]
    for row in failures[:MAX_COMMANDS]:
        print(f"  failed trial {row['trial']} ({row['category']}): {row['command']}")
    if len(failures) > MAX_COMMANDS:
        print(f"  ... {len(failures) - MAX_COMMANDS} more failures: column `command` of trials.parquet")
    for path in result.written:
        print(f"  wrote {path}")
