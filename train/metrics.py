"""Evaluation metrics (the paper's appendix) with confidence intervals, NumPy.

Per episode n, from the rollout records:
- GSR_n (paper rule): the object stays within `radius` (5 cm) of the lift goal
  for `hold_steps` (20) consecutive steps. `gsr_latched` is the UniDexGrasp code
  rule beside it: within `radius` on any single step.
- SAD_n: distance (m) from the fingertip contacts to the intended contact region,
  taken at the episode's last live step.
- mSAD: mean SAD over successful episodes, reported in cm.
- ISR: mean over ALL episodes of (GSR_n and SAD_n < 4 cm).
- SD: mean pairwise Euclidean distance of the final joint configurations of the
  successful episodes.
Intervals: Wilson for rates, Student t for mSAD, a bootstrap over successful
episodes for SD.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import stats


def hold_success(goal_dist: np.ndarray, alive: np.ndarray, radius: float,
                 hold_steps: int) -> np.ndarray:
  """Paper rule: `hold_steps` consecutive live steps within `radius`.

  Args:
    goal_dist: `(E, T)` object-to-goal distance per step (m).
    alive: `(E, T)` bool, False after the episode ended.
    radius: success radius (m).
    hold_steps: consecutive steps required.

  Returns:
    `(E,)` bool.
  """
  inside = (np.asarray(goal_dist) < radius) & np.asarray(alive, bool)
  run = np.zeros(inside.shape[0], np.int64)
  best = np.zeros(inside.shape[0], np.int64)
  for t in range(inside.shape[1]):
    run = np.where(inside[:, t], run + 1, 0)
    best = np.maximum(best, run)
  return best >= hold_steps


def latched_success(goal_dist: np.ndarray, alive: np.ndarray,
                    radius: float) -> np.ndarray:
  """UniDexGrasp code rule: within `radius` on any live step. `(E,)` bool."""
  return np.any((np.asarray(goal_dist) < radius) & np.asarray(alive, bool), axis=1)


OUTCOMES = ("success", "not_lifted", "lifted_not_reached", "reached_not_held")


def outcomes(goal_dist: np.ndarray, object_height: np.ndarray, alive: np.ndarray,
             radius: float, hold_steps: int, lift_threshold: float) -> np.ndarray:
  """(E,) index into OUTCOMES of each episode: where a failed one stopped.

  success: the 20-step rule held; reached_not_held: within `radius` of the goal
  on some step (the latched rule) but not for `hold_steps` in a row;
  lifted_not_reached: the object rose more than `lift_threshold` above its
  height on the first step, never reaching the goal; not_lifted: neither.

  Args:
    goal_dist, object_height: (E, T) per step (m); alive: (E, T) bool.
  """
  alive = np.asarray(alive, bool)
  h = np.asarray(object_height, np.float64)
  rise = np.where(alive, h, -np.inf).max(axis=1) - h[:, 0]
  held = hold_success(goal_dist, alive, radius, hold_steps)
  reached = latched_success(goal_dist, alive, radius)
  return np.where(held, 0, np.where(reached, 3, np.where(rise > lift_threshold, 2,
                                                            1))).astype(np.int32)


def outcome_shares(codes: np.ndarray) -> dict[str, float]:
  """Share of episodes per OUTCOMES name."""
  codes = np.asarray(codes)
  n = max(codes.size, 1)
  return {name: float(np.sum(codes == k) / n) for k, name in enumerate(OUTCOMES)}


def last_alive(values: np.ndarray, alive: np.ndarray) -> np.ndarray:
  """`values (E, T, ...)` at each episode's last live step -> `(E, ...)`."""
  alive = np.asarray(alive, bool)
  idx = np.maximum(alive.shape[1] - 1 - np.argmax(alive[:, ::-1], axis=1), 0)
  return np.asarray(values)[np.arange(alive.shape[0]), idx]


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
  """Wilson score interval of a binomial rate; (nan, nan) for n = 0."""
  if n == 0:
    return (math.nan, math.nan)
  z = stats.norm.ppf(0.5 + confidence / 2)
  p = successes / n
  denom = 1 + z * z / n
  centre = (p + z * z / (2 * n)) / denom
  half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
  return (max(0.0, centre - half), min(1.0, centre + half))


def t_interval(x: np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
  """Student-t interval of a mean; (nan, nan) with fewer than 2 samples."""
  x = np.asarray(x, np.float64)
  if x.size < 2:
    return (math.nan, math.nan)
  half = stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
  return (float(x.mean() - half), float(x.mean() + half))


def style_diversity(joints: np.ndarray) -> float:
  """Mean pairwise Euclidean distance of `(S, J)` joint vectors; nan if S < 2."""
  q = np.asarray(joints, np.float64)
  if q.shape[0] < 2:
    return math.nan
  sq = np.sum(q * q, axis=1)
  d2 = np.maximum(sq[:, None] + sq[None, :] - 2 * q @ q.T, 0.0)
  iu = np.triu_indices(q.shape[0], k=1)
  return float(np.mean(np.sqrt(d2[iu])))


def bootstrap_interval(x: np.ndarray, statistic, confidence: float = 0.95,
                       samples: int = 2000, seed: int = 0) -> tuple[float, float]:
  """Percentile bootstrap of `statistic(x[resampled rows])`."""
  x = np.asarray(x)
  if x.shape[0] < 2:
    return (math.nan, math.nan)
  rng = np.random.default_rng(seed)
  # Pairwise statistics cost O(S^2) per resample: fewer resamples for big S.
  samples = min(samples, max(100, int(2e8 // max(x.shape[0], 1) ** 2)))
  vals = []
  for _ in range(samples):
    v = statistic(x[rng.integers(0, x.shape[0], x.shape[0])])
    if not math.isnan(v):
      vals.append(v)
  if not vals:
    return (math.nan, math.nan)
  lo, hi = np.percentile(vals, [50 * (1 - confidence), 50 * (1 + confidence)])
  return (float(lo), float(hi))


def _rate(flags: np.ndarray, confidence: float) -> dict[str, Any]:
  flags = np.asarray(flags, bool)
  k, n = int(flags.sum()), int(flags.size)
  return {"value": k / n if n else math.nan, "ci": list(wilson_interval(k, n, confidence)),
          "n": n}


def intent_hits(success: np.ndarray, sad: np.ndarray, isr_threshold: float) -> np.ndarray:
  """`(E,)` bool: the episodes ISR counts (success and a SAD under the threshold;
  a nan SAD never counts)."""
  sad = np.asarray(sad, np.float64)
  return np.asarray(success, bool) & np.isfinite(sad) & (sad < isr_threshold)


def summarize(success: np.ndarray, success_latched: np.ndarray, sad: np.ndarray,
              final_joints: np.ndarray, *, isr_threshold: float = 0.04,
              confidence: float = 0.95, bootstrap_samples: int = 2000,
              seed_index: np.ndarray | None = None) -> dict[str, Any]:
  """All metrics of a set of episodes, with intervals.

  Args:
    success: `(E,)` bool, paper rule.
    success_latched: `(E,)` bool, latched rule.
    sad: `(E,)` SAD per episode (m); nan where the env gives none.
    final_joints: `(E, J)` final joint configurations.
    isr_threshold: SAD threshold of ISR (m).
    confidence: interval level.
    bootstrap_samples: bootstrap resamples for SD.
    seed_index: optional `(E,)` seed of each episode: per-seed GSR is reported.

  Returns:
    {"gsr", "gsr_latched", "isr": {"value", "ci", "n"}, "msad_cm", "sd":
     {"value", "ci", "n"}, "per_seed_gsr": [...]}.
  """
  success = np.asarray(success, bool)
  sad = np.asarray(sad, np.float64)
  sad_ok = success & np.isfinite(sad)
  msad = sad[sad_ok] * 100.0
  has_sad = np.isfinite(sad).any()
  out = {
      "episodes": int(success.size),
      "gsr": _rate(success, confidence),
      "gsr_latched": _rate(success_latched, confidence),
      "isr": (_rate(intent_hits(success, sad, isr_threshold), confidence)
              if has_sad else {"value": math.nan, "ci": [math.nan, math.nan], "n": 0}),
      "msad_cm": {"value": float(msad.mean()) if msad.size else math.nan,
                  "ci": list(t_interval(msad, confidence)), "n": int(msad.size)},
  }
  succ_joints = np.asarray(final_joints)[success]
  out["sd"] = {"value": style_diversity(succ_joints),
               "ci": list(bootstrap_interval(succ_joints, style_diversity, confidence,
                                             bootstrap_samples)),
               "n": int(succ_joints.shape[0])}
  if seed_index is not None:
    seed_index = np.asarray(seed_index)
    out["per_seed_gsr"] = [float(success[seed_index == s].mean())
                           for s in np.unique(seed_index)]
  return out
