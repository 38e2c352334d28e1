"""Env throughput: control steps per second with the full reward, many objects.

    python -m second_grasp_jax.envs.bench                  # 1,024 / 4,096 / 16,384 worlds
    python -m second_grasp_jax.envs.bench --quick          # small CPU run
    python -m second_grasp_jax.envs.bench --worlds 64 --steps 20 --impl jax
    python -m second_grasp_jax.envs.bench --impl warp jax   # both, warp the headline
    python -m second_grasp_jax.envs.bench --worlds 16384 --merge   # one count per call

Each world count builds the Brax-wrapped env (vmap + episode bookkeeping +
auto-reset, exactly what PPO runs) over a synthetic bank of `--objects` distinct
random box/capsule objects (or a run's data dirs via --set data.*=...), jits a
`lax.scan` of `--steps` control steps with random actions, and times it after
compilation. MuJoCo Playground's LeapCubeReorient runs in the same process as
the peer reference (playground 0.2.0 fetches mujoco_menagerie's LEAP meshes at
run time; offline, visual-only stand-in meshes take their place, see below).
Writes docs/results/env.json and docs/benchmarks/env.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import sys
import time


from second_grasp_jax.hardware import cpu_model as _cpu_model  # pylint: disable=g-import-not-at-top


def _time_rollout(reset, step, num_worlds: int, num_steps: int, action_size: int,
                  seed: int = 0):
  """Compiles and times `num_steps` steps of a batched env; returns stats."""
  import jax  # pylint: disable=g-import-not-at-top
  import jax.numpy as jnp  # pylint: disable=g-import-not-at-top

  def rollout(state, key):
    def body(carry, k):
      s = carry
      a = jax.random.uniform(k, (num_worlds, action_size), minval=-1.0, maxval=1.0)
      s = step(s, a)
      return s, (jnp.mean(s.reward), jnp.sum(s.metrics.get(
          "nan_resets", jnp.zeros(num_worlds))))
    keys = jax.random.split(key, num_steps)
    return jax.lax.scan(body, state, keys)

  reset_j = jax.jit(reset)
  roll_j = jax.jit(rollout)
  t0 = time.perf_counter()
  state = reset_j(jax.random.split(jax.random.PRNGKey(seed), num_worlds))
  jax.block_until_ready(state)
  t_reset = time.perf_counter() - t0
  print(f"  {num_worlds} worlds: reset compiled+ran in {t_reset:.1f} s",
        file=sys.stderr, flush=True)
  t0 = time.perf_counter()
  out = roll_j(state, jax.random.PRNGKey(seed + 1))
  jax.block_until_ready(out)
  t_compile = time.perf_counter() - t0
  print(f"  {num_worlds} worlds: rollout compiled+ran in {t_compile:.1f} s",
        file=sys.stderr, flush=True)
  state = out[0]
  t0 = time.perf_counter()
  out = roll_j(state, jax.random.PRNGKey(seed + 2))
  jax.block_until_ready(out)
  t_run = time.perf_counter() - t0
  rewards, nan_resets = out[1]
  return dict(
      steps_per_s=num_worlds * num_steps / t_run, run_s=t_run,
      reset_and_compile_s=t_reset, rollout_compile_s=t_compile,
      mean_reward=float(jnp.mean(rewards)), nan_resets=float(jnp.sum(nan_resets)),
  ), state


def _impl_entry(lift: dict) -> dict:
  """{"lift", "control_steps_per_s", "distinct_objects"} of one impl's
  world-count -> stats table, world counts in increasing order."""
  lift = dict(sorted(lift.items(), key=lambda kv: int(kv[0])))
  return {"lift": lift,
          "control_steps_per_s": {n: st["steps_per_s"] for n, st in lift.items()},
          "distinct_objects": max((st["distinct_objects"] for st in lift.values()),
                                  default=0)}


def merge_previous(report: dict, old: dict) -> None:
  """Adds to `report` (in place) the world counts and peer run of an earlier
  report of the same machine, headline impl, env and step count."""
  if not all(old.get(k) == report[k] for k in ("machine", "impl", "env", "steps")):
    return
  # Reports from before by_impl hold one impl's table under "lift".
  old_by_impl = old.get("by_impl") or {old["impl"]: {"lift": old.get("lift", {})}}
  for impl, entry in old_by_impl.items():
    mine = report["by_impl"].get(impl, {"lift": {}})
    report["by_impl"][impl] = _impl_entry({**entry.get("lift", {}), **mine["lift"]})
  if not report["playground"].get("ok") and old.get("playground", {}).get("ok"):
    report["playground"] = old["playground"]
    report["playground_leap_steps_per_s"] = old["playground_leap_steps_per_s"]


def default_impls(have_gpu: bool) -> list[str]:
  """["warp", "jax"] on a GPU where MuJoCo Warp imports, else ["jax"]."""
  if have_gpu:
    try:
      import mujoco_warp  # noqa: F401  pylint: disable=g-import-not-at-top,unused-import
      return ["warp", "jax"]
    except ImportError:
      pass
  return ["jax"]


def bench_lift(args) -> dict:
  import jax  # pylint: disable=g-import-not-at-top
  import numpy as np  # pylint: disable=g-import-not-at-top
  from second_grasp_jax import config as config_lib  # pylint: disable=g-import-not-at-top
  from second_grasp_jax import envs  # pylint: disable=g-import-not-at-top
  from second_grasp_jax.envs import lift  # pylint: disable=g-import-not-at-top

  cfg = lift.default_config(args.env)
  cfg = config_lib.apply_overrides(cfg, {"impl": args.impl,
                                         "data.synthetic_objects": args.objects,
                                         "warp.max_worlds": max(args.worlds)})
  cfg = config_lib.apply_overrides(cfg, args.set)
  env = envs.load(args.env, config=cfg)
  results, distinct = {}, 0
  for n in args.worlds:
    wrapped = envs.wrap_for_brax_training(env, episode_length=cfg.episode_length)
    stats, state = _time_rollout(wrapped.reset, wrapped.step, n, args.steps,
                                 env.action_size)
    ids = np.asarray(state.info["object_id"])
    stats["distinct_objects"] = int(len(np.unique(ids)))
    distinct = max(distinct, stats["distinct_objects"])
    results[str(n)] = stats
    print(f"{args.env} impl={args.impl} worlds={n}: "
          f"{stats['steps_per_s']:,.0f} control steps/s "
          f"({stats['distinct_objects']} distinct objects, compile "
          f"{stats['rollout_compile_s']:.1f} s, nan_resets {stats['nan_resets']:.0f})",
          flush=True)
    del wrapped, state
  return dict(results=results, distinct=distinct, bank_rows=env.bank.size,
              config=cfg.to_dict(), devices=[str(d) for d in jax.devices()])


# The LEAP meshes playground 0.2.0 reads from mujoco_menagerie (cloned from the
# network at run time). All of them are visual-only (class "visual": contype 0,
# conaffinity 0, density 0), so small stand-in meshes leave the physics, and
# so the timing, unchanged.
_LEAP_VISUAL_MESHES = ("palm_right", "base", "proximal", "medial", "distal", "tip",
                       "thumb_base", "thumb_proximal", "thumb_distal", "thumb_tip")
_STANDIN_OBJ = ("v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\n"
                "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")


def _use_menagerie_standins(mjx_env) -> str:
  """Points playground at stand-in LEAP visual meshes when menagerie is absent."""
  if mjx_env.MENAGERIE_PATH.exists():
    return "menagerie"
  import tempfile  # pylint: disable=g-import-not-at-top
  root = pathlib.Path(tempfile.mkdtemp(prefix="menagerie_standins_"))
  assets = root / "leap_hand" / "assets"
  assets.mkdir(parents=True)
  for name in _LEAP_VISUAL_MESHES:
    (assets / f"{name}.obj").write_text(_STANDIN_OBJ)
  mjx_env.MENAGERIE_PATH = type(mjx_env.MENAGERIE_PATH)(root)
  return "stand-in visual meshes (physics unchanged)"


def bench_playground(num_worlds: int, num_steps: int, impl: str = "jax") -> dict:
  """MuJoCo Playground's LeapCubeReorient, timed the same way (guarded).

  Runs with the same MJX `impl` as our env; for warp, contacts are allocated for
  `num_worlds` worlds (Playground's own 30 per world).
  """
  try:
    from mujoco_playground._src import mjx_env  # pylint: disable=g-import-not-at-top
    from mujoco_playground._src import wrapper as pg_wrapper  # pylint: disable=g-import-not-at-top
    from mujoco_playground._src.manipulation.leap_hand import reorient  # pylint: disable=g-import-not-at-top
    from second_grasp_jax import compat  # pylint: disable=g-import-not-at-top
    compat.install_legacy_clip()  # playground 0.2.0 calls jnp.clip(a_max=...)
    meshes = _use_menagerie_standins(mjx_env)
    env = reorient.CubeReorient(config_overrides={
        "impl": impl, "naconmax": 30 * num_worlds})
    wrapped = pg_wrapper.wrap_for_brax_training(
        env, episode_length=env._config.episode_length)  # pylint: disable=protected-access
    stats, _ = _time_rollout(wrapped.reset, wrapped.step, num_worlds, num_steps,
                             env.action_size)
    stats["ctrl_dt"] = float(env._config.ctrl_dt)  # pylint: disable=protected-access
    stats["sim_dt"] = float(env._config.sim_dt)  # pylint: disable=protected-access
    print(f"playground LeapCubeReorient worlds={num_worlds}: "
          f"{stats['steps_per_s']:,.0f} control steps/s", flush=True)
    return {"ok": True, "results": {str(num_worlds): stats}, "leap_meshes": meshes,
            "impl": impl}
  except Exception as e:  # pylint: disable=broad-except
    msg = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    print(f"playground LeapCubeReorient not run: {msg}", flush=True)
    return {"ok": False, "error": msg}


def _markdown(report: dict) -> str:
  lines = [
      "# Environment throughput (MJX lift env)", "",
      f"Command: `{report['command']}`  ",
      f"Machine: {report['machine']}; jax devices {report['devices']}; "
      f"impls {', '.join(report.get('by_impl') or [report['impl']])}; measured {report['date']}; 1-minute load average "
      f"at the end {report['load_average_1min']} (other jobs share a CPU machine).",
      "",
      f"Control at {1 / report['ctrl_dt']:.0f} Hz, {report['substeps']} substeps "
      f"of {report['sim_dt'] * 1000:.2f} ms; full reward, Brax episode + "
      "auto-reset wrappers; random actions; synthetic objects "
      f"({report['bank_rows']} bank rows).", "",
      "| env | impl | worlds | distinct objects | control steps/s | compile (s) | nan resets |",
      "|---|---|---:|---:|---:|---:|---:|",
  ]
  by_impl = report.get("by_impl") or {report["impl"]: {"lift": report["lift"]}}
  for impl, entry in by_impl.items():
    for n, s in entry["lift"].items():
      lines.append(f"| {report['env']} | {impl} | {n} | {s['distinct_objects']} | "
                   f"{s['steps_per_s']:,.0f} | {s['rollout_compile_s']:.1f} | "
                   f"{s['nan_resets']:.0f} |")
  pg = report["playground"]
  if pg.get("ok"):
    for n, s in pg["results"].items():
      lines.append(f"| Playground LeapCubeReorient (peer) | {pg.get('impl', '')} | "
                   f"{n} | 1 | {s['steps_per_s']:,.0f} | "
                   f"{s['rollout_compile_s']:.1f} | - |")
  else:
    lines += ["", f"Playground LeapCubeReorient (peer) was not run: {pg['error']}"]
  lines += ["", "Numbers are only those this command produced on the machine named "
            "above."]
  return "\n".join(lines) + "\n"


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("--env", default="ShadowLift")
  parser.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096, 16384])
  parser.add_argument("--steps", type=int, default=100)
  parser.add_argument("--objects", type=int, default=512)
  parser.add_argument("--impl", nargs="+", default=None, choices=("jax", "warp"),
                      help="one or more MJX impls, timed one after the other in "
                      "this process (default: warp then jax where MuJoCo Warp "
                      "imports and a GPU is visible, else jax); the first is the "
                      "headline and the peer's impl")
  parser.add_argument("--playground-worlds", type=int, default=4096)
  parser.add_argument("--no-playground", action="store_true")
  parser.add_argument("--quick", action="store_true",
                      help="CPU-sized run: 16 worlds, 5 steps, 16 objects")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="env config override (repeatable)")
  parser.add_argument("--merge", action="store_true",
                      help="merge into an existing --out-json of the same machine, "
                      "impl, env and --steps (run world counts as separate calls)")
  parser.add_argument("--out-json", default=None,
                      help="default docs/results/env.json (--quick: runs/bench-quick/)")
  parser.add_argument("--out-md", default=None, help="default docs/benchmarks/env.md")
  args = parser.parse_args(argv)
  from second_grasp_jax import io  # pylint: disable=g-import-not-at-top
  args.out_json = io.bench_output(args.out_json, "docs/results/env.json", args.quick)
  args.out_md = io.bench_output(args.out_md, "docs/benchmarks/env.md", args.quick)
  if args.quick:
    args.worlds, args.steps, args.objects = [16], 5, 16
    args.playground_worlds = 16
  import jax  # pylint: disable=g-import-not-at-top

  gpu = next((d.device_kind for d in jax.devices() if d.platform == "gpu"), None)
  impls = args.impl or default_impls(gpu is not None)
  by_impl = {}
  for impl in impls:
    by_impl[impl] = bench_lift(argparse.Namespace(**{**vars(args), "impl": impl}))
  lift_report = by_impl[impls[0]]
  pg = ({"ok": False, "error": "skipped (--no-playground)"} if args.no_playground
        else bench_playground(args.playground_worlds, args.steps, impls[0]))
  cfg = lift_report["config"]
  report = {
      "gpu": gpu,
      "cpu": f"{_cpu_model()} ({os.cpu_count()} cores)",
      "machine": gpu or f"{_cpu_model()} ({os.cpu_count()} cores, CPU only)",
      "devices": lift_report["devices"],
      "load_average_1min": round(os.getloadavg()[0], 2),
      "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
      "command": "python -m second_grasp_jax.envs.bench " + " ".join(
          sys.argv[1:] if argv is None else argv),
      "env": args.env, "impl": impls[0], "steps": args.steps,
      "ctrl_dt": cfg["ctrl_dt"], "sim_dt": cfg["sim_dt"],
      "substeps": round(cfg["ctrl_dt"] / cfg["sim_dt"]),
      "bank_rows": lift_report["bank_rows"],
      "playground_leap_steps_per_s": (
          {n: s["steps_per_s"] for n, s in pg["results"].items()} if pg.get("ok")
          else {str(args.playground_worlds): None}),
      "playground": pg,
      "by_impl": {impl: _impl_entry(r["results"]) for impl, r in by_impl.items()},
      "config": cfg,
  }
  out_json = pathlib.Path(args.out_json)
  if args.merge and out_json.exists():  # keep world counts measured earlier
    try:
      old = json.loads(out_json.read_text())
    except (OSError, ValueError):
      old = {}
    merge_previous(report, old)
  # The headline keys: the first impl's table.
  report.update(report["by_impl"][report["impl"]])
  io.write_json(out_json, report)
  io.write_text(pathlib.Path(args.out_md), _markdown(report))
  print(json.dumps({k: report[k] for k in ("gpu", "control_steps_per_s",
                                           "distinct_objects",
                                           "playground_leap_steps_per_s")}))
  return 0


if __name__ == "__main__":
  sys.exit(main())
