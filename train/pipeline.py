"""The whole pipeline: objects -> renders -> contact -> ik -> train -> eval.

Each stage has a folder in the run directory (docs/architecture.md) and a
fingerprint: a hash of its config section, its extra inputs (e.g. the files of
an imported mesh folder) and the fingerprints of the stages before it. A stage
whose folder holds `stamp.json` with the same fingerprint is skipped; otherwise
it runs (each stage resumes its own partial work) and writes the stamp last.
`until` stops after a stage. `reuse_from` lists other run directories whose
stage folders are used as-is when their stamp matches (ablation variants share
objects and renders with the main run this way).
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from second_grasp_jax import config as cfglib
from second_grasp_jax import io

STAGES = ("objects", "render", "contact", "ik", "train", "eval")
STAMP = "stamp.json"


@dataclasses.dataclass
class Context:
  """What a stage function sees."""
  cfg: cfglib.ConfigDict
  run_dir: pathlib.Path
  dirs: dict[str, pathlib.Path]  # stage -> its folder (possibly reused)
  fingerprints: dict[str, str]
  resume: bool = True


StageFn = Callable[[Context], None]


def stage_dir(run_dir: pathlib.Path, stage: str, cfg: cfglib.ConfigDict) -> pathlib.Path:
  """The architecture's layout: renders/, contact/, ik/<hand>/, ..."""
  rel = {"objects": "objects", "render": "renders", "contact": "contact",
         "ik": f"ik/{cfg.hand}", "train": "train", "eval": "eval"}[stage]
  return run_dir / rel


def _dir_digest(path: str) -> list[list[str]]:
  """(relative path, sha256) of every file of a user mesh folder."""
  root = pathlib.Path(path)
  if not root.is_dir():
    raise ValueError(f"objects.import_dir {path!r} is not a folder")
  return [[str(p.relative_to(root)), io.file_sha256(p)]
          for p in sorted(root.rglob("*")) if p.is_file()]


def _train_inputs(cfg: cfglib.ConfigDict) -> dict[str, Any]:
  """cfg.train as the train stage's fingerprint sees it: the starting checkpoint
  by content (its path may move; a new file there is a new start), and left out
  when unset so runs made before the option keep their fingerprints."""
  from second_grasp_jax.train import checkpoint
  d = {k: v for k, v in cfg.train.to_dict().items()
       if k not in ("keep_checkpoints", "log_every_steps", "init_from")}
  if cfg.train.init_from:
    d["init_sha256"] = io.file_sha256(checkpoint.resolve(cfg.train.init_from))
  return d


def import_split(cfg: cfglib.ConfigDict) -> str:
  """The split imported meshes are recorded in: `objects.import_split`, or
  "train" when unset (the run trains on them; `make eval OBJECTS=DIR` sets
  "test_unseen")."""
  return cfg.objects.import_split or "train"


def stage_inputs(stage: str, cfg: cfglib.ConfigDict) -> Any:
  """The config section (and extra inputs) a stage's fingerprint covers."""
  if stage == "objects":
    # An option at its "off" default is left out, so runs made before it
    # keep their fingerprints.
    off_when_unset = ("collision_split_min_gain", "collision_handle_arcs",
                      "import_scale_extent")
    d = {k: v for k, v in cfg.objects.to_dict().items()
         if k != "workers" and not (k in off_when_unset and not v)}
    # The split matters only for imported meshes. Procedural runs keep the
    # value the fingerprint had when it was the default.
    d["import_split"] = (import_split(cfg) if cfg.objects.import_dir
                         else "test_unseen")
    if cfg.objects.import_dir:
      d["import_files"] = _dir_digest(cfg.objects.import_dir)
    return d
  if stage == "render":
    return cfg.render.to_dict()
  if stage == "contact":
    return {"contact": cfg.contact.to_dict(),
            "points": cfg.guidance.contact_points}
  if stage == "ik":
    from second_grasp_jax.ik import pipeline as ik_pipeline
    return {"hand": cfg.hand, "ik": ik_pipeline.fingerprint_config(cfg.ik)}
  if stage == "train":
    from second_grasp_jax.train import envio
    inputs = {k: cfg[k].to_dict() for k in ("env", "guidance", "ppo", "network")}
    # The env by its resolved name: "" and the hand's own name are one env, and
    # runs made when the default was "ShadowLift" keep their fingerprints.
    inputs["env"]["name"] = envio.env_name(cfg)
    return inputs | {
        "seed": cfg.seed, "hand": cfg.hand,
        "train": _train_inputs(cfg)}
  if stage == "eval":
    return cfg.eval.to_dict() | {"episode_length": cfg.ppo.episode_length}
  raise ValueError(f"unknown stage {stage!r}; stages: {STAGES}")


def checkpoint_fingerprint(cfg: cfglib.ConfigDict, ik_fingerprint: str) -> str:
  """The train stage's fingerprint without `train.max_minutes`: raising the time
  budget reruns the stage (and eval) but resumes the same checkpoints."""
  inputs = stage_inputs("train", cfg)
  inputs["train"] = {k: v for k, v in inputs["train"].items() if k != "max_minutes"}
  return io.tree_fingerprint("train", inputs, ik_fingerprint)


def fingerprints(cfg: cfglib.ConfigDict, until: str | None = None) -> dict[str, str]:
  """Chained fingerprints: each stage's covers everything upstream. With
  `until`, only the stages up to it: a run that stops there does not read the
  inputs of later ones (`train.init_from`'s checkpoint, which an exported
  policy's config names as a path on the machine that trained it)."""
  out, prev = {}, ""
  for stage in STAGES:
    prev = io.tree_fingerprint(stage, stage_inputs(stage, cfg), prev)
    out[stage] = prev
    if stage == until:
      break
  return out


class ConfigError(ValueError):
  """A config the stages would reject, found before any of them runs."""
  user_facing = True  # the CLI prints the message without a traceback


def check_config(cfg: cfglib.ConfigDict, until: str | None = None) -> None:
  """Checks what a run up to `until` would otherwise find wrong only when it
  gets there: the hand's env, and the env configs the train and eval stages
  build (`env.overrides` with what the stages add; a typo there used to
  surface after the objects, renders, contact maps and pseudo poses had been
  made).

  Raises:
    ConfigError: naming the key.
  """
  if until is not None and STAGES.index(until) < STAGES.index("train"):
    return
  from second_grasp_jax import envs
  from second_grasp_jax.envs import lift
  from second_grasp_jax.train import envio
  # The env configs the train and eval stages build, less the data folders
  # (placeholders here: only the keys and values are checked).
  dirs = {k: pathlib.Path(k) for k in ("objects", "contact", "ik")}
  try:
    name = envio.env_name(cfg)
    train_over = envio.env_overrides(cfg, dirs)
    for over in (train_over, {**train_over, **envio.eval_overrides(cfg)}):
      lift.validate_config(cfglib.apply_overrides(envs.default_config(name), over))
  except ValueError as e:
    raise ConfigError(f"env config (env.overrides, hand, ppo, eval): {e}") from None


def read_stamp(folder: pathlib.Path) -> dict[str, Any] | None:
  p = folder / STAMP
  return io.read_json(p) if p.exists() else None


def is_done(folder: pathlib.Path, fingerprint: str) -> bool:
  stamp = read_stamp(folder)
  return stamp is not None and stamp.get("fingerprint") == fingerprint


def run(cfg: cfglib.ConfigDict, run_dir: io.PathLike, *,
        until: str | None = None,
        resume: bool = True,
        stage_fns: Mapping[str, StageFn] | None = None,
        reuse_from: Sequence[io.PathLike] = (),
        log: Callable[[str], None] = print) -> dict[str, str]:
  """Runs the stages in order, skipping those already done.

  Args:
    cfg: the full config (train/config.py).
    run_dir: `runs/<config>`.
    until: the last stage to run (inclusive); None: all.
    resume: passed to stages (training resumes from its checkpoints).
    stage_fns: stage -> function; defaults to the real stages (`STAGE_FNS`).
    reuse_from: other run dirs whose matching stage folders are reused.
    log: one line per stage.

  Returns:
    stage -> "cached" | "reused" | "ran", for the stages visited.

  Raises:
    ValueError: for an unknown `until`.
    ConfigError: for a hand or env override the train stage would reject.
  """
  if until is not None and until not in STAGES:
    raise ValueError(f"--until {until!r} is not a stage; stages: {STAGES}")
  check_config(cfg, until)
  run_dir = pathlib.Path(run_dir)
  run_dir.mkdir(parents=True, exist_ok=True)
  fns = dict(STAGE_FNS)
  fns.update(stage_fns or {})
  fps = fingerprints(cfg, until)
  dirs = {s: stage_dir(run_dir, s, cfg) for s in STAGES}
  ctx = Context(cfg=cfg, run_dir=run_dir, dirs=dirs, fingerprints=fps,
                resume=resume)
  io.write_text(run_dir / "config.json", cfglib.to_json(cfg) + "\n")
  status: dict[str, str] = {}
  for stage in STAGES:
    fp = fps[stage]
    if is_done(dirs[stage], fp):
      status[stage] = "cached"
    else:
      for other in reuse_from:
        cand = stage_dir(pathlib.Path(other), stage, cfg)
        if is_done(cand, fp):
          dirs[stage] = cand
          status[stage] = "reused"
          break
    if stage not in status:
      t0 = time.time()
      log(f"[{stage}] running (fingerprint {fp})")
      fns[stage](ctx)
      io.write_json(dirs[stage] / STAMP, {
          "stage": stage, "fingerprint": fp, "inputs": stage_inputs(stage, cfg),
          "seconds": round(time.time() - t0, 2), "finished": time.strftime(
              "%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
      status[stage] = "ran"
      log(f"[{stage}] done in {time.time() - t0:.1f} s -> {dirs[stage]}")
    else:
      log(f"[{stage}] {status[stage]}: {dirs[stage]}")
    if stage == until:
      break
  return status


# --------------------------------------------------------------------------
# The real stages (imported lazily: each pulls in its own heavy dependencies).


def _objects(ctx: Context) -> None:
  from second_grasp_jax import objects
  c = ctx.cfg.objects
  out = ctx.dirs["objects"]
  overrides = {"collision.split_min_gain": c.collision_split_min_gain,
               "collision.handle_arcs": c.collision_handle_arcs}
  if c.import_scale_extent:
    overrides["imports.scale_extent"] = c.import_scale_extent
  if c.import_dir:
    objects.import_meshes(c.import_dir, out, scale=c.import_scale or None,
                          seed=c.seed, split=import_split(ctx.cfg),
                          config_overrides=overrides)
  else:
    objects.make_dataset(out, c.n_per_category, c.seed,
                         categories=list(c.categories) or None, workers=c.workers,
                         config_overrides=overrides)


def _render(ctx: Context) -> None:
  from second_grasp_jax.contact import render
  cfg = cfglib.apply_overrides(render.default_config(), _flat(ctx.cfg.render))
  render.render_dataset(ctx.dirs["objects"], ctx.dirs["render"], cfg)


def _contact(ctx: Context) -> None:
  from second_grasp_jax.contact import maps
  cfg = cfglib.apply_overrides(maps.default_config(), _flat(ctx.cfg.contact))
  path = maps.build_contact_maps(ctx.dirs["objects"], ctx.dirs["render"],
                                 ctx.dirs["contact"], cfg)
  select_contact_points(path, ctx.cfg.guidance.contact_points)


def select_contact_points(maps_path: io.PathLike, which: str) -> None:
  """Makes `valid`/`scores` of contact_maps.npz the chosen SGCR stage's set.

  The ablation's "contact map without SGCR" uses `valid_semantic` (cross-view
  refinement, no local-convexity step); downstream stages read `valid` only.
  The full-SGCR arrays are kept as `valid_sgcr`/`scores_sgcr`.
  """
  if which == "valid":
    return
  z = io.read_npz(maps_path)
  if "valid_sgcr" not in z:
    z["valid_sgcr"], z["scores_sgcr"] = z["valid"], z["scores"]
  z["valid"] = z[which]
  score_key = {"valid_semantic": "scores_semantic", "valid_raw": "scores_raw"}[which]
  z["scores"] = np.where(z["valid"], z[score_key], 0.0).astype(np.float32)
  io.write_npz(maps_path, **z)


def _ik(ctx: Context) -> None:
  from second_grasp_jax.ik import pipeline as ik_pipeline
  cfg = cfglib.apply_overrides(ik_pipeline.default_config(), _flat(ctx.cfg.ik))
  ik_pipeline.run_ik(ctx.dirs["contact"], ctx.cfg.hand, out_dir=ctx.dirs["ik"],
                     cfg=cfg, objects_dir=ctx.dirs["objects"])


def _gpu_preset_on_cpu_warning(cfg: cfglib.ConfigDict, backend: str) -> str | None:
  """A warning when a preset sized for a GPU is about to train on the CPU."""
  if backend != "cpu" or int(cfg.ppo.num_envs) < 1024:
    return None
  return (f"warning: {int(cfg.ppo.num_envs)} envs (config {cfg.get('name', '?')}) are "
          "sized for a GPU, and jax has only its CPU backend here. Install a CUDA "
          "jax into .venv (docs/gpu.md) or use --config cpu-smoke.")


def _train(ctx: Context) -> None:
  import jax
  from second_grasp_jax.train import envio, ppo
  warning = _gpu_preset_on_cpu_warning(ctx.cfg, jax.default_backend())
  if warning:
    print(warning, file=sys.stderr, flush=True)
  env = envio.make_env(ctx.cfg, ctx.dirs, "train")
  ppo.train(env, ctx.cfg, ctx.dirs["train"], wrap_env_fn=envio.wrap_fn(),
            resume=ctx.resume,
            fingerprint=checkpoint_fingerprint(ctx.cfg, ctx.fingerprints["ik"]),
            obs_layout=envio.obs_layout(env))


def _eval(ctx: Context) -> None:
  from second_grasp_jax.train import envio, evaluate, video
  names = envio.index_names(ctx.dirs)
  evaluate.evaluate(ctx.dirs["train"] / "policy", envio.eval_env(ctx.cfg, ctx.dirs),
                    ctx.cfg, ctx.dirs["eval"], categories=names["categories"],
                    intents=names["intents"], object_ids=names["ids"],
                    render_fn=video.render_rollout)


def _flat(section: cfglib.ConfigDict) -> dict[str, Any]:
  """Nested ConfigDict -> {"a.b": value} overrides."""
  out: dict[str, Any] = {}

  def walk(prefix, node):
    for k, v in node.items():
      key = f"{prefix}{k}"
      if isinstance(v, (dict, cfglib.ConfigDict)):
        walk(key + ".", v)
      else:
        out[key] = v
  walk("", section)
  return out


STAGE_FNS: dict[str, StageFn] = {"objects": _objects, "render": _render,
                                 "contact": _contact, "ik": _ik,
                                 "train": _train, "eval": _eval}
