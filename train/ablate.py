"""`second-grasp ablate`: the paper's ablation table, by config.

Each variant of `ablate.variants` (dotted overrides) is run through the whole
pipeline in `<run>/ablate/<name>/` with the budget `ablate.num_timesteps`;
stages whose fingerprint matches the main run's or an earlier variant's
(objects, renders, often contact maps and pseudo poses) are reused, not
recomputed. The table
(pseudo pose / contact map / SGCR marks, GSR and SD on seen and unseen
categories) goes to `<run>/eval/ablation.md` and `ablation.json`.
"""

from __future__ import annotations

import math
import pathlib
from typing import Sequence

from second_grasp_jax import config as cfglib
from second_grasp_jax import io


def variant_config(cfg: cfglib.ConfigDict, name: str) -> cfglib.ConfigDict:
  """The config of ablation variant `name`.

  Raises:
    ValueError: naming an unknown variant.
  """
  variants = cfg.ablate.variants
  if name not in variants:
    raise ValueError(f"unknown ablation variant {name!r}; variants: {sorted(variants)}")
  over = list(variants[name])
  if cfg.ablate.num_timesteps:
    over.append(f"ppo.num_timesteps={int(cfg.ablate.num_timesteps)}")
  return cfglib.apply_overrides(cfg, over)


def marks(cfg: cfglib.ConfigDict) -> dict[str, bool]:
  return {"pseudo_pose": bool(cfg.guidance.pose_reward),
          "contact_map": bool(cfg.guidance.contact_reward),
          "sgcr": cfg.guidance.contact_points == "valid"}


def _cell(split_report, key: str, scale: float = 1.0) -> str:
  if split_report is None:
    return "n/a"
  v = split_report["overall"][key]["value"]
  return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{scale * v:.2f}"


def table(rows: list[dict]) -> str:
  yes = lambda b: "✓" if b else "✗"
  out = ["| variant | pseudo pose | contact map | SGCR | seen GSR % | seen SD | "
         "unseen GSR % | unseen SD |", "|---|---|---|---|---|---|---|---|"]
  for r in rows:
    rep = r.get("eval") or {"splits": {}}
    seen, unseen = rep["splits"].get("test_seen"), rep["splits"].get("test_unseen")
    m = r["marks"]
    out.append(f"| {r['name']} | {yes(m['pseudo_pose'])} | {yes(m['contact_map'])} | "
               f"{yes(m['sgcr'])} | {_cell(seen, 'gsr', 100)} | {_cell(seen, 'sd')} | "
               f"{_cell(unseen, 'gsr', 100)} | {_cell(unseen, 'sd')} |")
  return "\n".join(out) + "\n"


def run(cfg: cfglib.ConfigDict, run_dir: io.PathLike,
        variants: Sequence[str] | None = None, resume: bool = True,
        stage_fns=None) -> str:
  """Runs the variants and writes the table; returns its Markdown.

  Raises:
    pipeline.ConfigError: before any variant, for an env config none could run.
  """
  from second_grasp_jax.progress import warn
  from second_grasp_jax.train import pipeline
  # A bad env config would fail every variant below, each with only a warning.
  pipeline.check_config(cfg)
  run_dir = pathlib.Path(run_dir)
  rows = []
  # Reuse the main run's stage folders and every variant's from earlier runs.
  done_dirs = [run_dir] + sorted(p for p in (run_dir / "ablate").glob("*") if p.is_dir())
  order = [n for n in cfg.ablate.order if n in cfg.ablate.variants]
  order += sorted(n for n in cfg.ablate.variants if n not in order)
  for name in variants or order:
    vcfg = variant_config(cfg, name)
    vdir = run_dir / "ablate" / name
    row = {"name": name, "marks": marks(vcfg), "run_dir": str(vdir)}
    try:
      row["status"] = pipeline.run(vcfg, vdir, resume=resume, stage_fns=stage_fns,
                                   reuse_from=list(done_dirs))
      done_dirs.append(vdir)
      report = vdir / "eval" / "eval.json"
      row["eval"] = io.read_json(report) if report.exists() else None
    except Exception as e:  # one failed variant must not lose the others
      warn(f"ablation variant {name!r} failed: {type(e).__name__}: {e}")
      row["error"] = f"{type(e).__name__}: {e}"
    rows.append(row)
  md = ("# Ablation (GSR: the paper's 20-step rule; SD: mean pairwise joint "
        f"distance)\n\nConfig `{cfg.name}`, {cfg.ablate.num_timesteps or cfg.ppo.num_timesteps}"
        " env steps per variant.\n\n" + table(rows))
  io.write_text(run_dir / "eval" / "ablation.md", md)
  io.write_json(run_dir / "eval" / "ablation.json",
                [{k: v for k, v in r.items() if k != "eval"} |
                 {"splits": {s: {"gsr": x["overall"]["gsr"], "sd": x["overall"]["sd"]}
                             for s, x in (r.get("eval") or {"splits": {}})["splits"].items()}}
                 for r in rows])
  return md
