"""GSR of one exported policy as its objects are scaled: how large an object
it lifts, and how much of that is size rather than mass.

Each condition `X` or `X:M` evaluates the policy on RUN's rows with
`eval.max_extent=X` (objects whose half bounding-box diagonal exceeds X
metres scaled down to X at constant density; 0 keeps them as made) and
`eval.mass_scale=M` (default 1); `=X` (or `=X:M`) uses `eval.fit_extent=X`
instead: every object scaled, up or down, to exactly X. One `second-grasp
eval --policy` per condition; its eval.json/md land in OUT/<condition>/ (":"
written "_m", "=" written "fit", e.g. OUT/0.15_m2/, OUT/fit0.06/; written
last, so a sweep that is stopped resumes: conditions with an eval.json are
skipped, and one that fails is reported and the rest still run; an
`eval.json.gz` in its place, as the results under docs/ are stored, counts
the same). Then one
table per split: OUT/size_sweep.md and .json, the objects' half diagonals
and masses as evaluated (`envs.object_bank.half_diagonal` over the convex
pieces, masses from the object records; with one `--category`), GSR with its
95 % interval, the share not lifted, ISR, and GSR by requested part.

`--paper` sweeps the paper's protocol as this project reads it: DexGraspNet
objects at scale factors 0.06, 0.08, 0.10, 0.12 and 0.15 (appendix,
"Simulation and Training Setup"), here every object at each of those half
diagonals (`=0.06,...,=0.15`). A last row pools the five conditions'
episodes (GSR and ISR, Wilson intervals), and a second table gives the pooled
GSR per category.

Usage (the eighteenth session's kettle table, docs/benchmarks/train.md):
  .venv/bin/python scripts/size_sweep.py --run RUN --policy DIR --out OUT \\
      --category kettle --split test_unseen \\
      --conditions 0.15,0.16,0.17,0.18,0,0.15:2,0:0.5
  the paper's protocol on every split:
  .venv/bin/python scripts/size_sweep.py --run RUN --policy DIR --out OUT \\
      --paper --split train,test_seen,test_unseen --seeds 0 --episodes 2
  add --collate-only to rebuild the tables from OUT alone.
"""
import argparse
import glob
import gzip
import json
import pathlib
import subprocess
import sys
from typing import NamedTuple

import numpy as np

from second_grasp_jax import io


PAPER_EXTENTS = (0.06, 0.08, 0.10, 0.12, 0.15)  # m: the paper's scale factors


class Condition(NamedTuple):
  """One evaluation's sizes: `extent` m (0: as made) as a cap on larger
  objects, or with `fit` the size of every object; masses x `mass_scale`."""
  extent: float
  mass_scale: float = 1.0
  fit: bool = False

  @property
  def label(self) -> str:
    return (("=" if self.fit else "") + f"{self.extent:g}"
            + (f":{self.mass_scale:g}" if self.mass_scale != 1 else ""))

  @property
  def tag(self) -> str:
    """The condition's folder name under OUT."""
    return self.label.replace(":", "_m").replace("=", "fit")


def parse_condition(text: str) -> Condition:
  """'0.15' -> Condition(0.15, 1.0); '0.15:2' -> Condition(0.15, 2.0);
  '=0.06' -> Condition(0.06, 1.0, fit=True). Raises ValueError."""
  fit = text.startswith("=")
  extent, _, mass = text[fit:].partition(":")
  x, m = float(extent), float(mass) if mass else 1.0
  if x < 0 or m <= 0 or (fit and x == 0):
    raise ValueError(f"--conditions {text!r}: need max_extent >= 0 (a fit > 0) "
                     "and mass_scale > 0")
  return Condition(x, m, fit)


def object_sizes(run: pathlib.Path, category: str, split: str
                 ) -> list[tuple[float, float]]:
  """(half diagonal m, mass kg) of RUN's objects of `category` in `split`, as
  made. An object whose record or collision file cannot be read is left out
  with a warning naming it (the sizes are only the table's context)."""
  from second_grasp_jax.envs import object_bank
  out = []
  for rec_path in sorted(glob.glob(str(run / "objects" / "*" / "record.json"))):
    try:
      rec = json.load(open(rec_path))
      if rec.get("category") != category or rec.get("split") != split:
        continue
      collision = dict(np.load(pathlib.Path(rec_path).parent / "collision.npz"))
      out.append((object_bank.half_diagonal(collision), float(rec["mass"])))
    except (OSError, KeyError, ValueError, TypeError) as e:
      print(f"warning: size_sweep: sizes leave out {rec_path}: {e}", file=sys.stderr)
  return out


def as_evaluated(sizes, cond: Condition):
  """Half diagonals and masses after the condition's scaling and mass factor."""
  hd = np.array([s[0] for s in sizes])
  mass = np.array([s[1] for s in sizes])
  if cond.fit:
    f = cond.extent / hd
  else:
    f = np.minimum(1.0, cond.extent / hd) if cond.extent > 0 else np.ones_like(hd)
  return hd * f, mass * f ** 3 * cond.mass_scale


def read_report(folder: pathlib.Path) -> dict | None:
  """The eval.json of a condition's folder, or its gzipped copy; None if neither."""
  for name, opener in (("eval.json", open), ("eval.json.gz", gzip.open)):
    if (folder / name).exists():
      with opener(folder / name, "rt") as f:
        return json.load(f)
  return None


def run_condition(a, cond: Condition) -> str:
  """Runs one evaluation into OUT/<tag>/; returns '' or an error line."""
  tag = cond.tag
  dest = pathlib.Path(a.out) / tag
  if read_report(dest) is not None:
    print(f"[{tag}] done already: {dest}", flush=True)
    return ""
  cats = "(" + "".join(f"'{c}'," for c in a.category) + ")"
  size_key = "eval.fit_extent" if cond.fit else "eval.max_extent"
  cmd = [sys.executable, "-m", "second_grasp_jax.cli", "eval", "--policy", a.policy,
         "--run-dir", a.run, "--set", "eval.num_videos=0",
         "--set", f"eval.seeds=({a.seeds},)", "--set",
         f"eval.episodes_per_object={a.episodes}", "--set", f"eval.max_envs={a.max_envs}",
         "--set", f"{size_key}={cond.extent}", "--set", f"eval.mass_scale={cond.mass_scale}"]
  if a.category:
    cmd += ["--set", f"eval.categories={cats}"]
  print(f"[{tag}] {' '.join(cmd[2:])}", flush=True)
  rc = subprocess.call(cmd)
  if rc:
    return f"{tag}: eval exited {rc}"
  from second_grasp_jax.train import evaluate_cli
  src = pathlib.Path(a.run) / f"eval_policy-{evaluate_cli.policy_tag(a.policy)}"
  for name in ("eval.md", "eval.json"):  # eval.json last: it marks the condition done
    io.write_bytes(dest / name, (src / name).read_bytes())
  return ""


def _rng(v) -> str:
  return f"{v[0]:.3g}-{v[1]:.3g}" if v else "-"


def _pct(v) -> str:
  return "-" if v is None else f"{100 * v:.1f}"


def part_rates(intent_parts: dict) -> dict[str, float]:
  """GSR per requested part name, pooled over categories by episodes: eval.json's
  `intent_parts` is keyed "category:part", and a mug's and a kettle's handle
  rows both count toward "handle"."""
  n, k = {}, {}
  for key, v in intent_parts.items():
    part = key.split(":", 1)[1]
    n[part] = n.get(part, 0) + v["episodes"]
    k[part] = k.get(part, 0.0) + v["gsr"] * v["episodes"]
  return {p: k[p] / n[p] for p in n if n[p]}


def table_row(cond: Condition, split_stats, sizes, parts):
  """One Markdown row and its JSON record from an eval.json split."""
  overall = split_stats["overall"]
  hd, mass = as_evaluated(sizes, cond) if sizes else ([], [])
  gsr, ci = overall["gsr"]["value"], overall["gsr"]["ci"]
  by_part = part_rates(split_stats["intent_parts"])
  rec = dict(condition=cond.tag, max_extent=0.0 if cond.fit else cond.extent,
             fit_extent=cond.extent if cond.fit else 0.0, mass_scale=cond.mass_scale,
             episodes=overall["episodes"], gsr=gsr, gsr_ci=ci,
             not_lifted=overall["outcomes"]["not_lifted"], isr=overall["isr"]["value"],
             gsr_by_part={p: by_part.get(p) for p in parts},
             half_diagonal_m=[float(np.min(hd)), float(np.max(hd))] if len(hd) else None,
             mass_kg=[float(np.min(mass)), float(np.max(mass))] if len(mass) else None)
  part_txt = " / ".join(_pct(by_part.get(p)) for p in parts)
  line = (f"| {cond.label} | {_rng(rec['half_diagonal_m'])} | {_rng(rec['mass_kg'])} | "
          f"{overall['episodes']} | {100 * gsr:.1f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] | "
          f"{100 * rec['not_lifted']:.1f} | {100 * rec['isr']:.1f} | {part_txt} |")
  return line, rec


def pooled(stats: list[dict]) -> dict:
  """Episodes, GSR and ISR (Wilson 95 % intervals) of several evaluations'
  episodes taken together; `stats` are eval.json `overall` or per-category
  records (each with episodes and gsr / isr values)."""
  from second_grasp_jax.train import metrics
  n = sum(int(s["episodes"]) for s in stats)
  out = {"episodes": n}
  for key in ("gsr", "isr"):
    k = int(round(sum(s[key]["value"] * s["episodes"] for s in stats)))
    out[key] = k / n if n else float("nan")
    out[key + "_ci"] = list(metrics.wilson_interval(k, n))
  return out


def pooled_line(p: dict, n_parts: int) -> str:
  """The pooled row of a split's table (`pooled`'s record)."""
  lo, hi = p["gsr_ci"]
  return (f"| pooled | - | - | {p['episodes']} | {100 * p['gsr']:.1f} "
          f"[{100 * lo:.1f}, {100 * hi:.1f}] | - | {100 * p['isr']:.1f} | "
          + " / ".join("-" * n_parts) + " |")


def category_table(split_stats: list[dict]) -> tuple[list[str], dict]:
  """Pooled GSR and ISR per category over several evaluations of one split:
  Markdown lines and {category: pooled record}."""
  cats = sorted({c for s in split_stats for c in s["per_category"]})
  recs = {c: pooled([s["per_category"][c] for s in split_stats
                     if c in s["per_category"]]) for c in cats}
  lines = ["| category | episodes | GSR % | ISR % |", "|---|---|---|---|"]
  for c, r in recs.items():
    lines.append(f"| {c} | {r['episodes']} | {100 * r['gsr']:.1f} "
                 f"[{100 * r['gsr_ci'][0]:.1f}, {100 * r['gsr_ci'][1]:.1f}] | "
                 f"{100 * r['isr']:.1f} |")
  return lines, recs


def split_table(split: str, reports: dict, sizes, paper: list | None,
                errors: list[str]) -> tuple[list[str], dict]:
  """One split's Markdown lines and JSON table: a row per condition in
  `reports` ({Condition: eval.json "splits"}), and with `paper` (the paper's
  conditions; None: no pooling) the pooled row and per-category table once
  all five sizes are in. Problems are appended to `errors`."""
  stats = {c: r.get(split) for c, r in reports.items()}
  parts = sorted({k.split(":", 1)[1] for s in stats.values() if s
                  for k in s["intent_parts"]})
  lines = ["| condition (max_extent[:mass_scale]; =fit) | half diagonal (m) | mass (kg) | "
           "episodes | GSR % | not lifted % | ISR % | GSR % by part: "
           + " / ".join(parts) + " |", "|---|---|---|---|---|---|---|---|"]
  records = []
  for cond, split_stats in stats.items():
    if not split_stats:
      errors.append(f"{cond.tag}: no {split} split in eval.json")
      continue
    line, rec = table_row(cond, split_stats, sizes, parts)
    lines.append(line)
    records.append(rec)
  table = {"rows": records}
  if paper is None:
    return lines, table
  done = [stats[c] for c in paper if stats.get(c)]
  if len(done) < len(PAPER_EXTENTS):
    errors.append(f"{split}: {len(done)} of the paper's {len(PAPER_EXTENTS)} sizes "
                  "evaluated; no pooled row")
    return lines, table
  table["pooled"] = pooled([s["overall"] for s in done])
  lines.append(pooled_line(table["pooled"], len(parts)))
  cat_lines, table["pooled_per_category"] = category_table(done)
  lines += ["", f"Pooled over the paper's five sizes, per category ({split}):", ""]
  return lines + cat_lines, table


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--run", required=True, help="run folder whose rows are evaluated")
  p.add_argument("--policy", required=True, help="exported policy folder")
  p.add_argument("--out", required=True)
  p.add_argument("--conditions", default="", help="comma list of X, X:M, =X or =X:M")
  p.add_argument("--paper", action="store_true",
                 help="the paper's five sizes (=0.06,...,=0.15) and pooled rows")
  p.add_argument("--category", action="append", default=[],
                 help="evaluate only this category (repeatable); sizes need one")
  p.add_argument("--split", default="test_unseen", help="comma list of splits to tabulate")
  p.add_argument("--seeds", default="0,1")
  p.add_argument("--episodes", type=int, default=4)
  p.add_argument("--max-envs", type=int, default=64)
  p.add_argument("--collate-only", action="store_true")
  a = p.parse_args()
  texts = [t for t in a.conditions.split(",") if t]
  if a.paper:
    texts += [f"={x:g}" for x in PAPER_EXTENTS]
  if not texts:
    p.error("give --conditions, --paper or both")
  conditions = []
  for text in texts:
    try:
      conditions.append(parse_condition(text))
    except ValueError as e:
      p.error(str(e))
  conditions = list(dict.fromkeys(conditions))  # --paper beside "=0.06": once each
  errors = []
  if not a.collate_only:
    for cond in conditions:
      err = run_condition(a, cond)
      if err:
        print(err, file=sys.stderr, flush=True)
        errors.append(err)
  reports = {}
  for cond in conditions:
    report = read_report(pathlib.Path(a.out) / cond.tag)
    if report is not None:
      reports[cond] = report["splits"]
  paper = [c for c in conditions if c.fit and c.mass_scale == 1
           and c.extent in PAPER_EXTENTS]
  sections, tables = [], {}
  for split in a.split.split(","):
    sizes = (object_sizes(pathlib.Path(a.run), a.category[0], split)
             if len(a.category) == 1 else [])
    lines, tables[split] = split_table(split, reports, sizes, paper if a.paper else None,
                                       errors)
    sections.append(f"## {split}\n\n" + "\n".join(lines) + "\n")
  out = pathlib.Path(a.out)
  header = (f"Policy `{a.policy}` on `{a.run}`"
            + (f", categories {', '.join(a.category)}" if a.category else "")
            + f"; seeds {a.seeds}, {a.episodes} episodes per row. Condition 0: "
            "objects as made; =X: every object at an X m half diagonal.\n\n")
  io.write_text(out / "size_sweep.md", header + "\n".join(sections))
  io.write_json(out / "size_sweep.json", {"policy": a.policy, "run": a.run,
                                          "splits": tables, "categories": a.category,
                                          "errors": errors})
  print("\n".join(sections))
  for err in errors:
    print("error:", err, file=sys.stderr)
  return 1 if errors else 0


if __name__ == "__main__":
  sys.exit(main())
