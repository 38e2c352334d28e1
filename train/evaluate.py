"""`make eval`: deterministic rollouts of an exported policy, metrics, report.

Rollouts run jitted and vmapped (`max_envs` episodes per batch) with the
exported policy (train/policy.py, no training code). Per split and seed, every
episode records per step the object-to-goal distance and the SAD, and at the end
the joint configuration, the object/intent row and (when the env reports it)
whether the hand touched the requested part. `metrics.summarize` turns these
into GSR (20-step rule and latched), mSAD, ISR and SD with 95 % intervals, per
split, per category and per intent; `eval.json` + `eval.md` are written, and a
few rollout videos. Each finished batch waits in `<out>/batches/` until the
report is written, so an interrupted evaluation resumes where it stopped.

What the env must expose (first name found in `state.metrics`, then
`state.info`; see KEYS):
  goal_dist ()   object-to-goal distance (m): both success rules are scored
                 here with eval.success_radius/success_steps. Without it, the
                 env's own `success` / `success_latched` flags are used.
  sad ()         fingertip-contact distance to the intended region (m)
  joint_pos (J,) the hand's joint configuration (`theta` in envs.LiftEnv)
  touched ()     1 when the fingertips touch the intended region (`contact/b`)
  object_height () the object's height above the table (m): optional; with it,
                 failed episodes are split by where they stopped (not lifted,
                 lifted but never at the goal, at the goal but not held;
                 `metrics.outcomes`)
  object_index (), intent_index ()  the episode's (object, intent), or the env's
                 bank row (`object_id`) mapped through `env.bank`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import pathlib
import re
import shutil
from typing import Any, Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from second_grasp_jax import io
from second_grasp_jax.progress import progress, warn
from second_grasp_jax.train import metrics as metrics_lib

BATCHES = "batches"  # finished batches of an unfinished evaluation (out_dir/)

# Quantity -> the names it may have in an env's metrics/info (first found wins).
KEYS = {
    "goal_dist": ("goal_dist",),
    "sad": ("sad", "contact/sad"),
    "joint_pos": ("joint_pos", "theta"),
    "touched": ("touched_intended_part", "contact/b"),
    "object_height": ("object_height",),
    "success": ("success",),
    "success_latched": ("success_latched",),
    "row": ("object_id",),
    "object_index": ("object_index",),
    "intent_index": ("intent_index",),
}
PER_STEP = ("goal_dist", "sad", "joint_pos", "touched", "success", "success_latched",
            "object_height")
AT_RESET = ("row", "object_index", "intent_index")


def _lookup(state, quantity: str):
  for name in KEYS[quantity]:
    if name in state.metrics:
      return state.metrics[name]
    if name in state.info:
      return state.info[name]
  return None


def make_rollout(env, policy_fn: Callable[[Any], jax.Array], episode_length: int):
  """A jitted `rollout(rngs (B, 2), rows (B,) | None) -> dict` of arrays.

  With `rows` (and an env with `reset_with_object`), episode b holds bank row
  rows[b]; otherwise the env draws its row. Returns `alive (B, T)` (True while
  the episode had not ended before that step), each PER_STEP quantity the env
  has as `(B, T, ...)`, and the AT_RESET ones as `(B,)`.
  """
  step = jax.vmap(env.step)

  def run(rngs, rows):
    if rows is None:
      state = jax.vmap(env.reset)(rngs)
    else:
      state = jax.vmap(env.reset_with_object)(rngs, rows)
    start = {k: _lookup(state, k) for k in AT_RESET}

    def body(carry, _):
      state, alive = carry
      nstate = step(state, policy_fn(state.obs))
      rec = {k: _lookup(nstate, k) for k in PER_STEP}
      rec = {k: v for k, v in rec.items() if v is not None}
      data = getattr(nstate, "data", None)
      if data is not None and hasattr(data, "qpos"):
        rec["qpos"] = data.qpos[:1]  # episode 0 only, for the video
      rec["alive"] = alive
      return (nstate, alive & ~(nstate.done > 0.5)), rec

    alive0 = jnp.ones(rngs.shape[0], bool)
    _, recs = jax.lax.scan(body, (state, alive0), None, length=episode_length)
    out = {k: jnp.swapaxes(v, 0, 1) for k, v in recs.items()}
    out.update({k: v for k, v in start.items() if v is not None})
    return out

  return jax.jit(run)


def episode_records(raw: Mapping[str, np.ndarray], cfg) -> dict[str, np.ndarray]:
  """Per-step rollout arrays -> per-episode records (success, SAD, joints).

  Raises:
    ValueError: when the env exposes neither `goal_dist` nor `success`.
  """
  alive = np.asarray(raw["alive"], bool)
  e = alive.shape[0]
  if "goal_dist" in raw:
    goal = np.asarray(raw["goal_dist"])
    success = metrics_lib.hold_success(goal, alive, cfg.eval.success_radius,
                                       cfg.eval.success_steps)
    latched = metrics_lib.latched_success(goal, alive, cfg.eval.success_radius)
  elif "success" in raw:  # the env's own (sticky) flags, same rules
    success = metrics_lib.last_alive(raw["success"], alive) > 0.5
    latched = (metrics_lib.last_alive(raw["success_latched"], alive) > 0.5
               if "success_latched" in raw else success)
  else:
    raise ValueError("env exposes neither 'goal_dist' nor 'success' in "
                     "metrics/info: cannot score GSR")
  rec = {
      "success": success,
      "success_latched": latched,
      "sad": (metrics_lib.last_alive(raw["sad"], alive).astype(np.float64)
              if "sad" in raw else np.full(e, np.nan)),
      "joints": (metrics_lib.last_alive(raw["joint_pos"], alive)
                 if "joint_pos" in raw else np.zeros((e, 0))),
      "object_index": np.asarray(raw.get("object_index", np.full(e, -1))).astype(int),
      "intent_index": np.asarray(raw.get("intent_index", np.zeros(e))).astype(int),
  }
  if "touched" in raw:
    rec["touched"] = metrics_lib.last_alive(raw["touched"], alive) > 0.5
  else:
    rec["touched"] = np.isfinite(rec["sad"]) & (rec["sad"] < cfg.eval.isr_threshold)
  if "goal_dist" in raw and "object_height" in raw:
    rec["outcome"] = metrics_lib.outcomes(
        raw["goal_dist"], raw["object_height"], alive, cfg.eval.success_radius,
        cfg.eval.success_steps, cfg.eval.lift_threshold)
  return rec


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
  return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _bank_rows(env) -> tuple[np.ndarray, np.ndarray] | None:
  """(object_index (K,), intent_index (K,)) of an env's bank rows, if it has one."""
  bank = getattr(env, "bank", None)
  if bank is None or not hasattr(env, "reset_with_object"):
    return None
  return np.asarray(bank.object_index), np.asarray(bank.intent_index)


# On the 2-core CPU box (jax 0.10.2), rollouts of the gpu preset's policy
# ((512, 256, 128), 200 steps) in batches of 32 or 64 stalled inside XLA's
# execution (about 4 % CPU; no batch done in 5 min at 64, in 3 at 32);
# batches of 16 ran at about 3 s each.
CPU_MAX_EVAL_ENVS = 16


def eval_batch(max_envs: int, backend: str) -> int:
  """Rollouts per jitted batch: `eval.max_envs`, at most 16 on the CPU."""
  if backend == "cpu" and max_envs > CPU_MAX_EVAL_ENVS:
    warn(f"eval.max_envs={max_envs} lowered to {CPU_MAX_EVAL_ENVS} on the CPU "
         "(larger batches stalled XLA on a 2-core CPU; train/README.md)")
    return CPU_MAX_EVAL_ENVS
  return max_envs


def env_digest(env) -> str:
  """What an env's episodes depend on besides the policy: its config and its
  bank's arrays (a remade objects, contact or ik stage changes them)."""
  config = getattr(env, "config", None)
  bank = getattr(env, "bank", None)
  arrays = {}
  if bank is not None and dataclasses.is_dataclass(bank):
    for f in dataclasses.fields(bank):
      v = getattr(bank, f.name)
      if hasattr(v, "shape"):
        a = np.ascontiguousarray(np.asarray(v))
        arrays[f.name] = [a.dtype.str, list(a.shape),
                          hashlib.sha256(a.tobytes()).hexdigest()]
  return io.tree_fingerprint(type(env).__name__,
                             config.to_dict() if hasattr(config, "to_dict") else None,
                             arrays)


def policy_digest(policy_dir: io.PathLike) -> str:
  """The exported policy by content (its folder may move)."""
  files = sorted(p for p in pathlib.Path(policy_dir).iterdir() if p.is_file())
  return io.tree_fingerprint([[p.name, io.file_sha256(p)] for p in files])


def evaluate_split(env, policy_fn, cfg, num_episodes: int, split: str,
                   rows: np.ndarray | None = None, rollout=None,
                   cache_dir: io.PathLike | None = None, fingerprint: str = ""
                   ) -> dict[str, np.ndarray]:
  """Runs `num_episodes` per seed on one env; returns the pooled records.

  An env with a bank and `reset_with_object` is swept row by row over `rows`
  (default: all its rows), so each (object, intent) gets the same number of
  episodes; another env draws its rows. `rollout` reuses a compiled rollout.
  With `cache_dir`, each finished batch is kept there under `fingerprint`
  (policy, env, eval settings: `evaluate` makes it), so an interrupted
  evaluation resumes at the first batch it had not finished.
  """
  rollout = rollout or make_rollout(env, policy_fn, cfg.ppo.episode_length)
  bank = _bank_rows(env)
  sweep = None
  if bank is not None:
    sweep = np.arange(len(bank[0])) if rows is None else np.asarray(rows)
    if sweep.size == 0:
      raise ValueError(f"split {split!r} has no rows")
  # A fixed batch size: every split reuses the one compiled rollout.
  batch = eval_batch(int(cfg.eval.max_envs), jax.default_backend())
  n_batches = math.ceil(num_episodes / batch)
  jobs = [(s, b) for s in cfg.eval.seeds for b in range(n_batches)]
  parts = []
  first_episode = None
  key_of_batches = io.tree_fingerprint(fingerprint, split, num_episodes, batch,
                                       sweep.tolist() if sweep is not None else None)
  for seed, b in progress(jobs, desc=f"eval {split}", unit="batch"):
    path = (pathlib.Path(cache_dir) / f"{split}_seed{seed}_batch{b}.npz"
            if cache_dir is not None else None)
    rec = _cached_batch(path, key_of_batches)
    if rec is None:
      rec = _run_batch(rollout, cfg, bank, sweep, int(seed), b, batch, num_episodes)
      if path is not None:
        io.write_npz(path, _key=np.array(key_of_batches), **rec)
    if first_episode is None and "_qpos" in rec:
      first_episode = {"qpos": rec["_qpos"],
                       "row": None if int(rec["_row"]) < 0 else int(rec["_row"])}
    parts.append({k: v for k, v in rec.items() if not k.startswith("_")})
  out = _concat(parts)
  if first_episode is not None:
    out["_first_qpos"] = first_episode["qpos"]
    out["_first_row"] = np.array(-1 if first_episode["row"] is None
                                 else first_episode["row"])
  return out


def _run_batch(rollout, cfg, bank, sweep, seed: int, b: int, batch: int,
               num_episodes: int) -> dict[str, np.ndarray]:
  """One batch of episodes -> its records (the first `take` of `batch`), with
  the first episode's qpos (`_qpos`, `_row`) for a video."""
  key = jax.random.fold_in(jax.random.PRNGKey(seed), b)
  rows = None
  if bank is not None:
    rows = jnp.asarray(sweep[(b * batch + np.arange(batch)) % sweep.size], jnp.int32)
  raw = jax.device_get(rollout(jax.random.split(key, batch), rows))
  extra = {}
  if "qpos" in raw:
    extra = {"_qpos": np.asarray(raw.pop("qpos"))[0],
             "_row": np.array(-1 if rows is None else int(np.asarray(rows)[0]))}
  if bank is not None:
    r = np.asarray(raw.get("row", rows))
    raw["object_index"], raw["intent_index"] = bank[0][r], bank[1][r]
  rec = episode_records(raw, cfg)
  take = min(batch, num_episodes - b * batch)
  rec = {k: v[:take] for k, v in rec.items()}
  rec["seed"] = np.full(take, seed)
  return {**rec, **extra}


def _cached_batch(path: pathlib.Path | None, key: str) -> dict[str, np.ndarray] | None:
  """A batch an earlier, interrupted evaluation finished under the same key."""
  if path is None or not path.exists():
    return None
  try:
    rec = io.read_npz(path)
  except Exception:  # noqa: BLE001 (a damaged file is only recomputed)
    return None
  if str(rec.pop("_key", "")) != key:
    return None
  return rec


def summarize_records(rec: Mapping[str, np.ndarray], cfg) -> dict[str, Any]:
  out = metrics_lib.summarize(
      rec["success"], rec["success_latched"], rec["sad"], rec["joints"],
      isr_threshold=cfg.eval.isr_threshold, confidence=cfg.eval.confidence,
      bootstrap_samples=cfg.eval.bootstrap_samples, seed_index=rec["seed"])
  if "outcome" in rec:
    out["outcomes"] = metrics_lib.outcome_shares(rec["outcome"])
  return out


def _touched_rate(touched: np.ndarray, cfg) -> dict[str, Any]:
  """{"value", "ci"}: the share of episodes that touched the requested part."""
  k, n = int(np.sum(touched)), int(np.size(touched))
  return {"value": k / n if n else math.nan,
          "ci": list(metrics_lib.wilson_interval(k, n, cfg.eval.confidence))}


def breakdown(rec: Mapping[str, np.ndarray], cfg,
              categories: Mapping[int, str] | None,
              intents: Mapping[tuple[int, int], str] | None,
              object_ids: Mapping[int, str] | None = None) -> dict[str, Any]:
  """Per-category metrics, and per-intent 'touched the requested part' rates
  (keyed "<object id>:<part>", the object index where no id is given)."""
  out: dict[str, Any] = {"per_category": {}, "intents": {}, "intent_parts": {}}
  obj = rec["object_index"]
  cat = np.array([(categories or {}).get(int(i), "unknown") for i in obj])
  for c in sorted(set(cat.tolist())):
    m = cat == c
    out["per_category"][c] = summarize_records({k: v[m] for k, v in rec.items()}, cfg)
  # Intent-conditioned: objects with several intents, each evaluated on its own;
  # the same episodes pooled by category and part ("neck 2" pools with "neck").
  part_masks: dict[str, np.ndarray] = {}
  for o in sorted(set(obj.tolist())):
    mo = obj == o
    its = sorted(set(rec["intent_index"][mo].tolist()))
    if len(its) < 2:
      continue
    for it in its:
      m = mo & (rec["intent_index"] == it)
      name = (intents or {}).get((o, it), f"intent{it}")
      n = int(m.sum())
      object_id = (object_ids or {}).get(o, str(o))
      out["intents"][f"{object_id}:{name}"] = {
          "object_index": o, "object_id": object_id, "intent_index": it,
          "part": name, "episodes": n,
          "touched_requested_part": _touched_rate(rec["touched"][m], cfg),
          "gsr": float(rec["success"][m].mean()) if n else math.nan,
      }
      key = f"{cat[mo][0]}:" + re.sub(r" \d+$", "", str(name))
      part_masks[key] = part_masks.get(key, np.zeros_like(m)) | m
  out["intent_parts"] = intent_parts(rec, part_masks, cfg)
  return out


def intent_parts(rec: Mapping[str, np.ndarray], part_masks: Mapping[str, np.ndarray],
                 cfg) -> dict[str, Any]:
  """Touched rate, ISR and GSR of each pooled group of intent episodes.

  Args:
    rec: per-episode arrays (touched, success, sad; `(E,)` each).
    part_masks: "category:part" -> `(E,)` bool episodes of that requested part.
  """
  out = {}
  for key in sorted(part_masks):
    m = part_masks[key]
    n = int(m.sum())
    hit = metrics_lib.intent_hits(rec["success"][m], rec["sad"][m], cfg.eval.isr_threshold)
    out[key] = {
        "episodes": n,
        "touched_requested_part": _touched_rate(rec["touched"][m], cfg),
        "isr": float(hit.mean()) if n else math.nan,
        "gsr": float(rec["success"][m].mean()) if n else math.nan,
    }
  return out


def fmt_rate(m: Mapping[str, Any]) -> str:
  """A rate of a report (`{"value", "ci"}`) as "12.3 [10.1, 14.8]" percent."""
  v, (lo, hi) = m["value"], m["ci"]
  if v is None or (isinstance(v, float) and math.isnan(v)):
    return "n/a"
  return f"{100 * v:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _fmt_mean(m: Mapping[str, Any], digits: int = 2) -> str:
  v, (lo, hi) = m["value"], m["ci"]
  if v is None or (isinstance(v, float) and math.isnan(v)):
    return "n/a"
  if isinstance(lo, float) and math.isnan(lo):
    return f"{v:.{digits}f}"
  return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _outcome_table(split: str, groups: Mapping[str, Mapping[str, Any]]) -> list[str]:
  """Where episodes stopped (metrics.OUTCOMES, % of episodes) per group."""
  groups = {k: v for k, v in groups.items() if "outcomes" in v}
  if not groups:
    return []
  names = metrics_lib.OUTCOMES
  lines = [f"\n## {split}: where episodes stopped (% of episodes)\n\n",
           "| category | " + " | ".join(n.replace("_", " ") for n in names) + " |\n",
           "|---|" + "---|" * len(names) + "\n"]
  for c, g in groups.items():
    lines.append(f"| {c} | " + " | ".join(f"{100 * g['outcomes'][n]:.1f}"
                                          for n in names) + " |\n")
  return lines


def _intent_table(title: str, key: str, rows: Mapping[str, Mapping[str, Any]],
                  with_isr: bool) -> list[str]:
  """A touched-the-requested-part table (nothing when there are no rows)."""
  if not rows:
    return []
  isr_head, isr_rule = (" ISR % |", "---|") if with_isr else ("", "")
  lines = [f"\n## {title}\n\n",
           f"| {key} | episodes | touched requested part % |{isr_head} GSR % |\n",
           f"|---|---|---|{isr_rule}---|\n"]
  for name, it in rows.items():
    isr = f" {100 * it['isr']:.1f} |" if with_isr else ""
    lines.append(f"| {name} | {it['episodes']} | {fmt_rate(it['touched_requested_part'])} |"
                 f"{isr} {100 * it['gsr']:.1f} |\n")
  return lines


def conditions(ev) -> list[str]:
  """How an evaluation departs from the objects as made (eval.md's note), e.g.
  ["objects larger than 0.15 m (half diagonal) scaled down to it"]."""
  out = []
  if float(ev.max_extent) > 0:
    out.append(f"objects larger than {float(ev.max_extent):g} m (half diagonal) "
               "scaled down to it (eval.max_extent)")
  if float(ev.fit_extent) > 0:
    out.append(f"every object scaled to a {float(ev.fit_extent):g} m half diagonal "
               "(eval.fit_extent)")
  if float(ev.object_scale) != 1.0:
    out.append(f"every object at x{float(ev.object_scale):g} size (eval.object_scale)")
  if float(ev.mass_scale) != 1.0:
    out.append(f"masses x{float(ev.mass_scale):g} (eval.mass_scale)")
  if tuple(ev.categories):
    out.append(f"categories {', '.join(ev.categories)} only (eval.categories)")
  return out


def markdown_table(report: Mapping[str, Any]) -> str:
  """The eval.md text: one row per split, then per-category and intent rows."""
  head = ("| split | episodes | GSR % (20-step) | GSR % (latched) | mSAD cm | ISR % "
          "| SD |\n|---|---|---|---|---|---|---|\n")

  def row(name, s):
    return (f"| {name} | {s['episodes']} | {fmt_rate(s['gsr'])} | "
            f"{fmt_rate(s['gsr_latched'])} | {_fmt_mean(s['msad_cm'])} | "
            f"{fmt_rate(s['isr'])} | {_fmt_mean(s['sd'])} |\n")

  lines = ["# Evaluation\n\n",
           f"Policy: `{report.get('policy_dir', '')}`; {report.get('note', '')}\n\n",
           "95 % intervals: Wilson (rates), t (mSAD), bootstrap (SD), over "
           "episodes pooled across seeds. GSR (20-step) is the paper's rule "
           "(5 cm of the goal for 20 consecutive steps); latched is UniDexGrasp's "
           "code rule.\n\n", head]
  for split, s in report["splits"].items():
    lines.append(row(split, s["overall"]))
  for split, s in report["splits"].items():
    if s["per_category"]:
      lines += [f"\n## {split}: per category\n\n", head.replace("split", "category")]
      for c, cs in s["per_category"].items():
        lines.append(row(c, cs))
      lines += _outcome_table(split, {"all": s["overall"], **s["per_category"]})
    lines += _intent_table(f"{split}: requested parts (objects with several intents, pooled)",
                           "category:part", s.get("intent_parts", {}), with_isr=True)
    lines += _intent_table(f"{split}: intent-conditioned (objects with several intents)",
                           "object:intent", s["intents"], with_isr=False)
  return "".join(lines)


def evaluate(policy_dir: io.PathLike, make_env: Callable[[str], Any], cfg,
             out_dir: io.PathLike, *,
             num_episodes: Callable[[Any], int] | int | None = None,
             categories: Mapping[int, str] | None = None,
             intents: Mapping[tuple[int, int], str] | None = None,
             object_ids: Mapping[int, str] | None = None,
             splits: tuple[str, ...] | None = None,
             render_fn: Callable[..., Any] | None = None) -> dict[str, Any]:
  """Evaluates the exported policy in `policy_dir` on every split.

  Args:
    policy_dir: an exported policy folder (train/export.py).
    make_env: split name -> an unwrapped env, or `(env, rows)` with the bank
      rows of that split (returning the same env object for every split
      compiles the rollout once); a split it cannot build (no objects) raises
      ValueError and is skipped with a warning.
    cfg: the full config (eval and ppo.episode_length are read).
    out_dir: receives eval.json, eval.md, videos/.
    num_episodes: episodes per seed, or a function of the env (default:
      `eval.episodes_per_object` x the env's `num_rows`/`num_objects`).
    categories: object index -> category, for the per-category breakdown.
    intents: (object index, intent index) -> part name.
    object_ids: object index -> id, naming the intent-conditioned rows.
    splits: defaults to `eval.splits`.
    render_fn: optional `(env, qpos (T, nq), row, path_stem, cfg) -> path`
      writing a video of the split's first episode (`video.render_rollout`).

  Returns:
    The report written to eval.json.
  """
  from second_grasp_jax.train import policy as policy_lib
  out_dir = pathlib.Path(out_dir)
  policy = policy_lib.load_policy(policy_dir)
  policy_fn = policy.__call__
  report: dict[str, Any] = {"policy_dir": str(policy_dir), "splits": {},
                            "skipped": [], "config": cfg.eval.to_dict(),
                            "episode_length": cfg.ppo.episode_length,
                            "device": str(jax.devices()[0].device_kind),
                            "note": f"episode length {cfg.ppo.episode_length}, "
                                    f"seeds {list(cfg.eval.seeds)}"
                                    + "".join(f"; {c}" for c in conditions(cfg.eval))}
  videos_left = int(cfg.eval.num_videos)
  compiled: dict[int, Any] = {}
  batch_keys: dict[int, str] = {}  # id(env) -> the key of its cached batches
  policy_key = policy_digest(policy_dir)
  for split in splits or tuple(cfg.eval.splits):
    try:
      env = make_env(split)
      rows = None
      if isinstance(env, tuple):
        env, rows = env
        if rows is not None and len(rows) == 0:
          raise ValueError("no objects in this split")
    except ValueError as e:
      warn(f"eval: split {split!r} skipped: {e}")
      report["skipped"].append({"split": split, "reason": str(e)})
      continue
    if callable(num_episodes):
      n = int(num_episodes(env))
    elif num_episodes:
      n = int(num_episodes)
    else:
      bank = _bank_rows(env)
      n_rows = (len(rows) if rows is not None else
                len(bank[0]) if bank is not None else getattr(env, "num_rows", 8))
      n = int(cfg.eval.episodes_per_object) * int(n_rows)
    if id(env) not in compiled:
      compiled[id(env)] = make_rollout(env, policy_fn, cfg.ppo.episode_length)
      batch_keys[id(env)] = io.tree_fingerprint(
          policy_key, env_digest(env), cfg.eval.to_dict(),
          int(cfg.ppo.episode_length),
          # a run resumed on another device kind starts over, so a report's
          # device names all its episodes
          str(jax.devices()[0].device_kind))
    rec = evaluate_split(env, policy_fn, cfg, n, split, rows=rows,
                         rollout=compiled[id(env)], cache_dir=out_dir / BATCHES,
                         fingerprint=batch_keys[id(env)])
    first_qpos = rec.pop("_first_qpos", None)
    first_row = int(rec.pop("_first_row", -1))
    report["splits"][split] = {"overall": summarize_records(rec, cfg),
                               **breakdown(rec, cfg, categories, intents, object_ids)}
    io.write_npz(out_dir / f"episodes_{split}.npz", **rec)
    if render_fn is not None and videos_left > 0:
      try:
        if first_qpos is None:
          raise ValueError("the env state has no data.qpos to render")
        path = render_fn(env, first_qpos, None if first_row < 0 else first_row,
                         out_dir / "videos" / f"{split}_0", cfg)
        report.setdefault("videos", []).append(str(path))
        videos_left -= 1
      except Exception as e:  # a missing GL backend must not lose the metrics
        warn(f"eval: video for {split!r} failed: {e}")
  io.write_text(out_dir / "eval.md", markdown_table(report))
  report = nan_to_none(report)  # strict JSON: NaN (no successes) -> null
  io.write_json(out_dir / "eval.json", report)
  shutil.rmtree(out_dir / BATCHES, ignore_errors=True)  # the report holds them now
  return report


def nan_to_none(x):
  if isinstance(x, float) and math.isnan(x):
    return None
  if isinstance(x, dict):
    return {k: nan_to_none(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [nan_to_none(v) for v in x]
  return x
