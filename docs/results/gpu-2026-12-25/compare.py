"""Side-by-side table of two `eval.json` reports (same rows, seeds, episodes).

    .venv/bin/python docs/results/gpu-2026-12-25/compare.py A/eval.json B/eval.json [--names a b]

Prints Markdown: per split GSR (20-step) and ISR; per category GSR of every
split; and, for the handle parts, how often the hand touched the part asked for.
Values are percentages with their 95 % intervals from the reports themselves.
"""

from __future__ import annotations

import argparse
import json

from second_grasp_jax.train.evaluate import fmt_rate

HANDLE_PARTS = ("mug:handle", "pan:handle", "kettle:handle", "mug:body", "kettle:body")


def _row(cells: list[str]) -> str:
  return "| " + " | ".join(cells) + " |"


def compare(reports: list[dict], names: list[str]) -> str:
  lines = [_row(["split", "metric", *names]), _row(["---"] * (2 + len(names)))]
  for split in reports[0]["splits"]:
    for metric in ("gsr", "isr"):
      cells = [fmt_rate(r["splits"][split]["overall"][metric]) for r in reports]
      lines.append(_row([split, metric.upper(), *cells]))
  lines += ["", _row(["split", "category", "episodes", *[f"GSR {n}" for n in names]]),
            _row(["---"] * (3 + len(names)))]
  for split in reports[0]["splits"]:
    for cat, stats in reports[0]["splits"][split]["per_category"].items():
      cells = [fmt_rate(r["splits"][split]["per_category"][cat]["gsr"]) for r in reports]
      lines.append(_row([split, cat, str(stats["episodes"]), *cells]))
  lines += ["", _row(["split", "asked for", "episodes",
                      *[f"touched it {n}" for n in names]]),
            _row(["---"] * (3 + len(names)))]
  for split in reports[0]["splits"]:
    parts = reports[0]["splits"][split]["intent_parts"]
    for part in HANDLE_PARTS:
      if part not in parts:
        continue
      cells = [fmt_rate(r["splits"][split]["intent_parts"][part]["touched_requested_part"]) for r in reports]
      lines.append(_row([split, part, str(parts[part]["episodes"]), *cells]))
  return "\n".join(lines)


def main() -> None:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("reports", nargs="+", help="eval.json files")
  ap.add_argument("--names", nargs="+", help="column names (default: A, B, ...)")
  a = ap.parse_args()
  names = a.names or [chr(ord("A") + i) for i in range(len(a.reports))]
  if len(names) != len(a.reports):
    ap.error("--names needs one name per report")
  reports = []
  for path in a.reports:
    with open(path) as f:
      reports.append(json.load(f))
  print(compare(reports, names))


if __name__ == "__main__":
  main()
