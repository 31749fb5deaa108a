"""The paper's table layouts (Table 4, Table 6) and the failure table, as markdown or fixed-width text."""

from __future__ import annotations

import math

from mjx_assembly.env.config import PAPER_EXPERIMENTS
from mjx_assembly.names import TABLE_TASK_TITLES


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def _pct(value: float | None) -> str:
    return _fmt(None if value is None else 100.0 * value, ".1f")


def markdown_table(header: list[list[str]] | list[str], rows: list[list[str]]) -> str:
    """A GitHub markdown table; a two-level header is flattened as 'group: column'."""
    if header and isinstance(header[0], list):
        groups, cols = header
        flat = [f"{g}: {c}" if g and c else (g or c) for g, c in zip(groups, cols)]
    else:
        flat = list(header)
    lines = ["| " + " | ".join(flat) + " |", "|" + "|".join("---" for _ in flat) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def table4(results: list[dict], experiment: int = 1) -> tuple[list[list[str]], list[list[str]]]:
    """Table 4 layout: a row per policy ('Assembly algorithm'), a column group per task (circular
    first) with time per assembly (s), standard deviation and success rate %."""
    tasks = [t for t in ("round", "square") if any(r["task"] == t for r in results)]
    labels = _unique([r["label"] for r in results])
    groups, cols = ["Assembly algorithm"], [""]
    for t in tasks:
        groups += [TABLE_TASK_TITLES[t]] * 3
        cols += ["Time per assembly(s)", "Standard deviation", "Success rate%"]
    rows = []
    for label in labels:
        row = [label]
        for t in tasks:
            s = _find(results, label=label, task=t, experiment=experiment)
            row += ([_fmt(s["time_per_assembly_s"], ".2f"), _fmt(s["time_std_s"], ".2f"),
                     _pct(s["success_rate"])] if s else ["-", "-", "-"])
        rows.append(row)
    return [groups, cols], rows


def failure_table(results: list[dict], experiment: int | None = None) -> tuple[list[str], list[list[str]]]:
    """What the paper's tables leave out: collision rate and how each failure ended."""
    header = ["Policy", "Task", "Experiment", "Trials", "Success rate%", "Collision rate%",
              "Collision", "Left workspace", "Timeout", "NaN", "NaN action", "Mean return",
              "Max force rate (N/s)", "Max torque rate (N·m/s)"]
    rows = []
    for r in results:
        if experiment is not None and r["experiment"] != experiment:
            continue
        s = r["summary"]
        f = s["failures"]
        rows.append([r["label"], r["task"], str(r["experiment"]), str(s["trials"]), _pct(s["success_rate"]),
                     _pct(s["collision_rate"]), str(f["collision"]), str(f["out_of_workspace"]),
                     str(f["timeout"]), str(f["nan"]), str(f.get("nan_action", 0)),
                     _fmt(s["mean_return"], ".2f"),
                     _fmt(s["max_force_rate"], ".2f"), _fmt(s["max_torque_rate"], ".3f")])
    return header, rows


def table6(results: list[dict], task: str = "square") -> tuple[list[list[str]], list[list[str]]]:
    """Table 6 layout: rows Experiment 1-4 (and 5 when it was run), a column group per policy
    with time per assembly (s) and success rate %."""
    labels = _unique([r["label"] for r in results if r["task"] == task])
    groups, cols = ["Experiment"], [""]
    for label in labels:
        groups += [label, label]
        cols += ["Time per assembly(s)", "Success rate%"]
    rows = []
    for e in sorted(set(PAPER_EXPERIMENTS) | {r["experiment"] for r in results}):
        row = [f"Experiment {e}"]
        for label in labels:
            s = _find(results, label=label, task=task, experiment=e)
            row += [_fmt(s["time_per_assembly_s"], ".2f"), _pct(s["success_rate"])] if s else ["-", "-"]
        rows.append(row)
    return [groups, cols], rows


def text_table(header: list[list[str]] | list[str], rows: list[list[str]]) -> str:
    """Fixed-width text table for the terminal; a grouped header gets a line of group titles, each
    written once over its first column."""
    grouped = bool(header) and isinstance(header[0], list)
    groups, cols = (header[0], header[1]) if grouped else ([], header)
    widths = [max(len(x) for x in col) for col in zip(cols, *rows)]
    if grouped and not any(cols[:1]):  # the row-label column is named by its group title
        widths[0] = max(widths[0], len(groups[0]))
    fmt = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()
    lines = []
    if grouped:
        line, pos = "", 0
        for i, (g, w) in enumerate(zip(groups, widths)):
            if g and (i == 0 or g != groups[i - 1]):
                line = line.ljust(pos) + g + " "
            pos += w + 2
        lines.append(line.rstrip())
    lines += [fmt(cols), "  ".join("-" * w for w in widths)] + [fmt(r) for r in rows]
    return "\n".join(lines)


def report_markdown(results: list[dict], experiments: list[int], with_table6: bool = True) -> str:
    """eval.md: Table 4 per experiment, Table 6 per task (with ``with_table6``), failure reasons."""
    parts = []
    for e in experiments:
        header, rows = table4(results, experiment=e)
        parts.append(f"## Table 4 layout: assembly results, experiment {e}\n\n"
                     f"{markdown_table(header, rows)}\n")
    if with_table6:
        for task in ("square", "round"):
            if any(r["task"] == task for r in results):
                header, rows = table6(results, task=task)
                parts.append(f"## Table 6 layout: generalization experiments, {task} hole\n\n"
                             f"{markdown_table(header, rows)}\n")
    header, rows = failure_table(results)
    parts.append(f"## Collisions and failure reasons (trial counts)\n\n{markdown_table(header, rows)}\n")
    parts.append("Time per assembly: mean simulated time (steps x ΔT) of the successful trials; "
                 "standard deviation over those trials. A trial is one env's first episode.\n")
    return "\n".join(parts)


def report_text(results: list[dict], experiments: list[int], with_table6: bool = True) -> str:
    """The same tables as :func:`report_markdown`, fixed-width for a terminal."""
    parts = []
    for e in experiments:
        header, rows = table4(results, experiment=e)
        parts.append(f"Table 4 layout (experiment {e}):\n{text_table(header, rows)}")
    if with_table6:
        for task in ("square", "round"):
            if any(r["task"] == task for r in results):
                header, rows = table6(results, task=task)
                parts.append(f"Table 6 layout ({task} hole):\n{text_table(header, rows)}")
    header, rows = failure_table(results)
    parts.append(f"Collisions and failure reasons:\n{text_table(header, rows)}")
    return "\n\n".join(parts)


def _unique(items: list[str]) -> list[str]:
    return list(dict.fromkeys(items))


def _find(results: list[dict], **match) -> dict | None:
    for r in results:
        if all(r[k] == v for k, v in match.items()):
            return r["summary"]
    return None
