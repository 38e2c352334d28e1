"""GSR of one exported policy as its objects are scaled: how large an object
it lifts, and how much of that is size rather than mass.

Each condition `X` or `X:M` evaluates the policy on RUN's rows with
`eval.max_extent=X` (objects whose half bounding-box diagonal exceeds X
metres scaled down to X at constant density; 0 keeps them as made) and
`eval.mass_scale=M` (default 1). One `second-grasp eval --policy` per
condition; its eval.json/md land in OUT/<condition>/ (":" written "_m",
e.g. OUT/0.15_m2/; written last, so a
sweep that is stopped resumes: conditions with an eval.json are skipped, and
one that fails is reported and the rest still run). Then the table:
OUT/size_sweep.md and .json, the objects' half diagonals and masses as
evaluated (`envs.object_bank.half_diagonal` over the convex pieces, masses
from the object records), GSR with its 95 % interval, the share not lifted,
ISR, and GSR by requested part.

Usage (the eighteenth session's kettle table, docs/benchmarks/train.md):
  .venv/bin/python scripts/size_sweep.py --run RUN --policy DIR --out OUT \\
      --category kettle --split test_unseen \\
      --conditions 0.15,0.16,0.17,0.18,0,0.15:2,0:0.5
  add --collate-only to rebuild the table from OUT alone.
"""
import argparse
import glob
import json
import pathlib
import subprocess
import sys

import numpy as np

from second_grasp_jax import io


def parse_condition(text: str) -> tuple[float, float]:
  """'0.15' -> (0.15, 1.0); '0.15:2' -> (0.15, 2.0). Raises ValueError."""
  extent, _, mass = text.partition(":")
  x, m = float(extent), float(mass) if mass else 1.0
  if x < 0 or m <= 0:
    raise ValueError(f"--conditions {text!r}: need max_extent >= 0 and mass_scale > 0")
  return x, m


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


def as_evaluated(sizes, max_extent: float, mass_scale: float):
  """Half diagonals and masses after eval.max_extent / eval.mass_scale."""
  hd = np.array([s[0] for s in sizes])
  mass = np.array([s[1] for s in sizes])
  f = np.minimum(1.0, max_extent / hd) if max_extent > 0 else np.ones_like(hd)
  return hd * f, mass * f ** 3 * mass_scale


def run_condition(a, tag: str, max_extent: float, mass_scale: float) -> str:
  """Runs one evaluation into OUT/<tag>/; returns '' or an error line."""
  dest = pathlib.Path(a.out) / tag
  if (dest / "eval.json").exists():
    print(f"[{tag}] done already: {dest}", flush=True)
    return ""
  cats = "(" + "".join(f"'{c}'," for c in a.category) + ")"
  cmd = [sys.executable, "-m", "second_grasp_jax.cli", "eval", "--policy", a.policy,
         "--run-dir", a.run, "--set", "eval.num_videos=0",
         "--set", f"eval.seeds=({a.seeds},)", "--set",
         f"eval.episodes_per_object={a.episodes}", "--set", f"eval.max_envs={a.max_envs}",
         "--set", f"eval.max_extent={max_extent}", "--set", f"eval.mass_scale={mass_scale}"]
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


def table_row(tag, split_stats, sizes, max_extent, mass_scale, parts):
  """One Markdown row and its JSON record from an eval.json split."""
  overall = split_stats["overall"]
  hd, mass = as_evaluated(sizes, max_extent, mass_scale) if sizes else ([], [])
  gsr, ci = overall["gsr"]["value"], overall["gsr"]["ci"]
  by_part = {k.split(":", 1)[1]: v["gsr"] for k, v in split_stats["intent_parts"].items()}
  rec = dict(condition=tag, max_extent=max_extent, mass_scale=mass_scale,
             episodes=overall["episodes"], gsr=gsr, gsr_ci=ci,
             not_lifted=overall["outcomes"]["not_lifted"], isr=overall["isr"]["value"],
             gsr_by_part={p: by_part.get(p) for p in parts},
             half_diagonal_m=[float(np.min(hd)), float(np.max(hd))] if len(hd) else None,
             mass_kg=[float(np.min(mass)), float(np.max(mass))] if len(mass) else None)
  rng = lambda v: f"{v[0]:.3g}-{v[1]:.3g}" if v else "-"
  part_txt = " / ".join("-" if by_part.get(p) is None else f"{100 * by_part[p]:.1f}"
                        for p in parts)
  label = f"{max_extent:g}" + (f":{mass_scale:g}" if mass_scale != 1 else "")
  line = (f"| {label} | {rng(rec['half_diagonal_m'])} | {rng(rec['mass_kg'])} | "
          f"{overall['episodes']} | {100 * gsr:.1f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] | "
          f"{100 * rec['not_lifted']:.1f} | {100 * rec['isr']:.1f} | {part_txt} |")
  return line, rec


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--run", required=True, help="run folder whose rows are evaluated")
  p.add_argument("--policy", required=True, help="exported policy folder")
  p.add_argument("--out", required=True)
  p.add_argument("--conditions", required=True, help="comma list of X or X:M")
  p.add_argument("--category", action="append", default=[],
                 help="evaluate only this category (repeatable); sizes need one")
  p.add_argument("--split", default="test_unseen")
  p.add_argument("--seeds", default="0,1")
  p.add_argument("--episodes", type=int, default=4)
  p.add_argument("--max-envs", type=int, default=64)
  p.add_argument("--collate-only", action="store_true")
  a = p.parse_args()
  conditions = []
  for text in a.conditions.split(","):
    try:
      conditions.append((text.replace(":", "_m"), *parse_condition(text)))
    except ValueError as e:
      p.error(str(e))
  errors = []
  if not a.collate_only:
    for tag, x, m in conditions:
      err = run_condition(a, tag, x, m)
      if err:
        print(err, file=sys.stderr, flush=True)
        errors.append(err)
  sizes = (object_sizes(pathlib.Path(a.run), a.category[0], a.split)
           if len(a.category) == 1 else [])
  stats = {}
  for tag, x, m in conditions:
    path = pathlib.Path(a.out) / tag / "eval.json"
    if path.exists():
      stats[tag] = (json.load(open(path))["splits"].get(a.split), x, m)
  parts = sorted({k.split(":", 1)[1] for s, _, _ in stats.values() if s
                  for k in s["intent_parts"]})
  lines = ["| condition (max_extent[:mass_scale]) | half diagonal (m) | mass (kg) | "
           "episodes | GSR % | not lifted % | ISR % | GSR % by part: "
           + " / ".join(parts) + " |", "|---|---|---|---|---|---|---|---|"]
  records = []
  for tag, (split_stats, x, m) in stats.items():
    if not split_stats:
      errors.append(f"{tag}: no {a.split} split in eval.json")
      continue
    line, rec = table_row(tag, split_stats, sizes, x, m, parts)
    lines.append(line)
    records.append(rec)
  out = pathlib.Path(a.out)
  header = (f"Policy `{a.policy}` on `{a.run}`, split {a.split}"
            + (f", categories {', '.join(a.category)}" if a.category else "")
            + f"; seeds {a.seeds}, {a.episodes} episodes per row. Condition 0: "
            "objects as made.\n\n")
  io.write_text(out / "size_sweep.md", header + "\n".join(lines) + "\n")
  io.write_json(out / "size_sweep.json", {"policy": a.policy, "run": a.run,
                                          "split": a.split, "categories": a.category,
                                          "rows": records, "errors": errors})
  print("\n".join(lines))
  for err in errors:
    print("error:", err, file=sys.stderr)
  return 1 if errors else 0


if __name__ == "__main__":
  sys.exit(main())
