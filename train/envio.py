"""The bridge from a run folder to the envs stage: which env, which rows.

`make_env(cfg, dirs, split)` builds `envs.load(...)` on the run's objects/,
contact/ and ik/<hand>/ folders, with the config's guidance switches and success
rule, and keeps only the bank rows (object, intent pairs) of `split` (the
training env never sees test objects). `eval_env(cfg, dirs)` builds one env with
every row plus the rows of each split, so evaluation compiles once.
"""

from __future__ import annotations

import pathlib
from typing import Any, Mapping

import numpy as np

from second_grasp_jax import config as cfglib
from second_grasp_jax import io

HAND_ENVS = {"shadow": "ShadowLift", "allegro": "AllegroLift", "leap": "LeapLift"}


def env_name(cfg: cfglib.ConfigDict) -> str:
  """`env.name`, or the env of `cfg.hand` when it is empty.

  Raises:
    ValueError: for a hand without an env, or an `env.name` of another hand's
      env (its pseudo poses, from ik/<hand>/, would not fit it).
  """
  if cfg.hand not in HAND_ENVS:
    raise ValueError(f"hand {cfg.hand!r} has no env; hands: {sorted(HAND_ENVS)}")
  name = cfg.env.name or HAND_ENVS[cfg.hand]
  if name in HAND_ENVS.values() and name != HAND_ENVS[cfg.hand]:
    raise ValueError(f"env.name={name} is not the env of hand={cfg.hand} "
                     f"({HAND_ENVS[cfg.hand]}); leave env.name empty to follow hand")
  return name


def run_data_dirs(dirs: Mapping[str, pathlib.Path]) -> dict[str, str]:
  """The env's data keys for a run's objects, contact maps and pseudo poses."""
  return {"data.objects_dir": str(dirs["objects"]),
          "data.contact_dir": str(dirs["contact"]),
          "data.pseudo_pose_dir": str(dirs["ik"])}


def env_overrides(cfg: cfglib.ConfigDict, dirs: Mapping[str, pathlib.Path]
                  ) -> dict[str, Any]:
  """Dotted overrides of the env config for this run."""
  over: dict[str, Any] = {
      **run_data_dirs(dirs),
      "episode_length": int(cfg.ppo.episode_length),
      "success.radius": float(cfg.eval.success_radius),
      "success.hold_steps": int(cfg.eval.success_steps),
  }
  over.update(cfglib.parse_overrides(cfg.env.overrides))  # same parser as --set
  # The guidance switches (the ablation table) win over env.overrides: with
  # the pseudo pose off, no term or start uses it; with the contact map off,
  # no term pays for touching the region.
  if not cfg.guidance.pose_reward:
    over.update({"reward.pose": 0.0, "randomize.pseudo_pose_reset": 0.0})
  if not cfg.guidance.contact_reward:
    over.update({"reward.contact": 0.0, "reward.intent": 0.0,
                 "reward.intent_gate": 0.0})
  return over


def object_splits(objects_dir: pathlib.Path) -> list[str]:
  """Split of each object, in manifest order."""
  from second_grasp_jax import objects
  return [o.split for o in objects.load_manifest(objects_dir).objects]


def split_rows(bank, splits: list[str], split: str) -> np.ndarray:
  """Bank rows whose object is in `split` (`(R,)` int32)."""
  obj = np.asarray(bank.object_index)
  return np.array([r for r, o in enumerate(obj) if 0 <= o < len(splits)
                   and splits[o] == split], np.int32)


def _load_full(cfg: cfglib.ConfigDict, dirs: Mapping[str, pathlib.Path],
               extra: Mapping[str, Any] | None = None):
  """The env on every row of the run, with `extra` overrides on top."""
  from second_grasp_jax import envs
  return envs.load(env_name(cfg),
                   config_overrides={**env_overrides(cfg, dirs), **(extra or {})})


def make_env(cfg: cfglib.ConfigDict, dirs: Mapping[str, pathlib.Path], split: str):
  """The env restricted to the rows of `split`.

  Raises:
    ValueError: when the split has no (object, intent) rows.
  """
  from second_grasp_jax import envs
  env = _load_full(cfg, dirs)
  rows = split_rows(env.bank, object_splits(pathlib.Path(dirs["objects"])), split)
  if rows.size == 0:
    raise ValueError(f"no (object, intent) rows in split {split!r}")
  if rows.size == env.bank.size:
    return env
  return envs.load(env_name(cfg), config=env.config, bank=env.bank.take(rows))


def eval_overrides(cfg: cfglib.ConfigDict) -> dict[str, Any]:
  """What evaluation changes in the training env's config (`eval_env`)."""
  ev = cfg.eval
  size, mass = float(ev.object_scale), float(ev.mass_scale)
  extra = {"randomize.mass_scale": (mass, mass), "randomize.object_scales": (size,),
           "randomize.max_scaled_extent": 0.0, "randomize.pseudo_pose_reset": 0.0,
           "randomize.part_weights": (), "data.max_extent": float(ev.max_extent),
           "data.fit_extent": float(ev.fit_extent)}
  if ev.impl:
    extra["impl"] = str(ev.impl)
  return extra


def eval_env(cfg: cfglib.ConfigDict, dirs: Mapping[str, pathlib.Path]):
  """`split -> (env, rows)` over one env holding every row.

  Evaluation sees the objects as they were made, from the default start:
  training's mass randomisation, scaled copies, pseudo-pose starts and part
  weights (`randomize.mass_scale`, `randomize.object_scales`,
  `randomize.pseudo_pose_reset`, `randomize.part_weights` in env.overrides)
  are switched off. For
  diagnosis, `eval.object_scale` / `eval.mass_scale` (default 1) evaluate every
  object at one uniform size (mass x s^3 with it) / one mass factor,
  `eval.max_extent` (m, default 0: off) scales the objects larger than that
  half diagonal down to it (the paper's protocol: 0.15), `eval.fit_extent`
  (m, default 0: off) scales every object to exactly that half diagonal, and
  `eval.categories` (default: all) keeps only those categories' rows;
  `eval.impl` (default: the env's) picks the physics, e.g. "c" for MuJoCo's C
  engine (envs/physics_c.py).
  """
  ev = cfg.eval
  # A policy's env.overrides may name its training run's data folders (e.g.
  # data.pseudo_pose_dir=runs/gpu_arcs/ik_hook); evaluated on another run, or
  # on a fresh clone without them, the rows are this run's.
  env = _load_full(cfg, dirs, {**eval_overrides(cfg), **run_data_dirs(dirs)})
  objects_dir = pathlib.Path(dirs["objects"])
  splits = object_splits(objects_dir)
  keep = tuple(ev.categories)
  if keep:
    from second_grasp_jax import objects  # pylint: disable=g-import-not-at-top
    cats = [o.category for o in objects.load_manifest(objects_dir).objects]
    unknown = sorted(set(keep) - set(cats))
    if unknown:
      raise ValueError(f"eval.categories: no objects of {unknown} in {objects_dir}")
    splits = [sp if c in keep else "" for sp, c in zip(splits, cats)]
  return lambda split: (env, split_rows(env.bank, splits, split))


def wrap_fn():
  from second_grasp_jax import envs
  return envs.wrap_for_brax_training


def obs_layout(env) -> dict[str, Any]:
  layout = getattr(env, "obs_layout", None)
  return dict(layout) if layout else {}


def index_names(dirs: Mapping[str, pathlib.Path]) -> dict[str, dict]:
  """{"categories": {object index: category}, "ids": {object index: object id},
  "intents": {(o, k): part}}. A mesh without a category (a plain user folder)
  is its own category, named by its id, so the per-category tables list each
  mesh; DexGraspNet and procedural categories are kept."""
  from second_grasp_jax import objects
  records = objects.load_manifest(dirs["objects"]).objects
  categories = {i: r.id if r.category == "unknown" else r.category
                for i, r in enumerate(records)}
  ids = {i: r.id for i, r in enumerate(records)}
  index_of = {oid: i for i, oid in ids.items()}
  intents: dict[tuple[int, int], str] = {}
  manifest = pathlib.Path(dirs["contact"]) / "manifest.json"
  if manifest.exists():
    rows = io.read_json(manifest).get("rows", [])
    counters: dict[int, int] = {}
    for row in rows:
      o = index_of.get(row.get("object_id"), row.get("object_index", -1))
      k = row.get("intent_index", counters.get(o, 0))
      counters[o] = k + 1
      intents[(int(o), int(k))] = str(row.get("part", f"intent{k}"))
  return {"categories": categories, "ids": ids, "intents": intents}
