"""Training curves (PNG) from `metrics.jsonl`: reward, success, length, terms."""

from __future__ import annotations

import json
import pathlib

from second_grasp_jax import io


def read_jsonl(path: io.PathLike) -> list[dict]:
  path = pathlib.Path(path)
  if not path.exists():
    return []
  return [json.loads(l) for l in path.read_text().splitlines() if l.strip()]


def plot(jsonl: io.PathLike, out_png: io.PathLike) -> pathlib.Path | None:
  """Plots episode metrics against env steps; None when there is nothing yet."""
  records = [r for r in read_jsonl(jsonl) if "episode/sum_reward" in r]
  if not records:
    return None
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  steps = [r["step"] for r in records]
  panels = [("episode/sum_reward", "episode return"),
            ("episode/success_rate", "success rate (training episodes)"),
            ("episode/length", "episode length")]
  terms = sorted({k for r in records for k in r
                  if k.startswith("episode/reward/")})
  fig, axes = plt.subplots(1, 4, figsize=(18, 3.6))
  for ax, (key, title) in zip(axes[:3], panels):
    ys = [r.get(key, float("nan")) for r in records]
    ax.plot(steps, ys)
    ax.set_title(title)
    ax.set_xlabel("env steps")
  for key in terms:
    axes[3].plot(steps, [r.get(key, float("nan")) for r in records],
                 label=key.split("/")[-1])
  axes[3].set_title("reward terms (episode sums)")
  axes[3].set_xlabel("env steps")
  if terms:
    axes[3].legend(fontsize=7)
  fig.tight_layout()
  with io.atomic_path(out_png, suffix=".png") as tmp:
    fig.savefig(tmp, dpi=90)
  plt.close(fig)
  return pathlib.Path(out_png)
