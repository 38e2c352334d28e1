"""`second-grasp eval`: the run's exported policy on its splits or on user meshes."""

from __future__ import annotations

import pathlib

from second_grasp_jax import io


def _config(config_arg: str, run_dir: pathlib.Path, overrides):
  from second_grasp_jax.train import config
  saved = run_dir / "config.json"
  # The run's own config (what the policy was trained with) wins over a preset.
  return config.load(str(saved) if saved.exists() else config_arg, overrides)


def cpu_impl_overrides(cfg, backend: str) -> tuple[str, ...]:
  """`cfg.env.overrides` with impl=warp swapped for impl=c (MuJoCo's C engine,
  the reference physics; faster than MJX's jax impl on a CPU) on a CPU backend,
  where MuJoCo Warp is slow, so a GPU-trained policy evaluates anywhere.
  `eval.impl` picks another."""
  from second_grasp_jax import config as cfglib
  over = tuple(cfg.env.overrides)
  if backend != "cpu":
    return over
  return tuple("impl=c" if cfglib.parse_overrides([o]).get("impl") == "warp" else o
               for o in over)


def policy_tag(policy_dir: pathlib.Path) -> str:
  """The <sha8> of `<run_dir>/eval_policy-<sha8>/`: policy.npz's sha256, cut."""
  return io.file_sha256(pathlib.Path(policy_dir) / "policy.npz")[:8]


def run(config_arg: str, run_dir: str, overrides=(), objects_dir: str | None = None,
        policy: str | None = None) -> int:
  """Evaluates `<run_dir>/train/policy`, or the exported policy folder `policy`
  (with the config it was trained with, into `<run_dir>/eval_policy-<sha8>/`),
  on the run's splits or on the meshes of `objects_dir`; returns the exit code."""
  import jax
  from second_grasp_jax import config as cfglib
  from second_grasp_jax.train import envio, evaluate, pipeline, video
  run_dir = pathlib.Path(run_dir)
  policy_dir = run_dir / "train" / "policy" if policy is None else pathlib.Path(policy)
  if not (policy_dir / "policy.json").exists():
    print(f"no exported policy in {policy_dir} (policy.json missing)"
          + ("; run `make train` first" if policy is None else ""))
    return 1
  if policy is None:
    cfg = _config(config_arg, run_dir, overrides)
  else:
    from second_grasp_jax.train import config
    cfg = config.load(str(policy_dir / "policy.json"), overrides)
  swapped = cpu_impl_overrides(cfg, jax.default_backend())
  if swapped != tuple(cfg.env.overrides) and not cfg.eval.impl:
    print("eval: the policy was trained under impl=warp (MuJoCo Warp, slow on a "
          "CPU); evaluating under impl=c (MuJoCo's C engine) on this CPU")
    cfg = cfglib.apply_overrides(cfg, {"env.overrides": swapped})
  if objects_dir is None:
    dirs = {s: pipeline.stage_dir(run_dir, s, cfg) for s in pipeline.STAGES}
    splits = tuple(cfg.eval.splits)
    if not (dirs["ik"] / "pseudo_poses.npz").exists():
      # e.g. an Allegro policy on a run folder made for the Shadow hand
      print(f"no pseudo poses for hand={cfg.hand} in {dirs['ik']}; make them with "
            f"`second-grasp ik --maps {dirs['contact']} --hand {cfg.hand}`")
      return 1
  else:
    src = pathlib.Path(objects_dir).resolve()
    ucfg = cfglib.apply_overrides(cfg, {
        "objects.import_dir": str(src),
        "objects.import_split": cfg.objects.import_split or "test_unseen"})
    fp = pipeline.fingerprints(ucfg, until="objects")["objects"][:8]
    user_dir = run_dir / "user" / f"{src.name}-{fp}"
    # Import, render, contact maps and pseudo poses for the user's meshes.
    pipeline.run(ucfg, user_dir, until="ik")
    dirs = {s: pipeline.stage_dir(user_dir, s, ucfg) for s in pipeline.STAGES}
    splits = tuple(sorted(set(envio.object_splits(dirs["objects"]))))
    cfg = ucfg
  out_dir = dirs["eval"]
  if policy is not None:  # beside the folder's own eval/, never over it
    out_dir = out_dir.with_name(f"eval_policy-{policy_tag(policy_dir)}")
  names = envio.index_names(dirs)
  report = evaluate.evaluate(policy_dir, envio.eval_env(cfg, dirs), cfg, out_dir,
                             categories=names["categories"], intents=names["intents"],
                             object_ids=names["ids"],
                             splits=splits, render_fn=video.render_rollout)
  for split, s in report["splits"].items():
    o = s["overall"]
    print(f"{split}: GSR {100 * o['gsr']['value']:.1f} % "
          f"(latched {100 * o['gsr_latched']['value']:.1f} %), "
          f"ISR {100 * o['isr']['value']:.1f} %, episodes {o['episodes']}")
  print(f"wrote {out_dir / 'eval.json'} and {out_dir / 'eval.md'}")
  return 0 if report["splits"] else 1
