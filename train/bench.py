"""PPO throughput on the MJX lift env: env steps per second including learning.

    python -m second_grasp_jax.train.bench --quick        # CPU: 8 envs, a few epochs
    python -m second_grasp_jax.train.bench --num-envs 1024 4096 8192   # a GPU

Trains the `gpu` preset's networks and PPO settings (with `num_envs` and a
short budget overridden) on the env's synthetic objects (no data stages
needed), three Brax epochs per size; the first epoch holds the compile, the
median of the others is the throughput. Prints a table, merges it into
docs/results/train.json under "bench" (with the device) and rewrites
docs/benchmarks/train.md.
"""

from __future__ import annotations

import argparse
import pathlib
import shlex
import sys
import tempfile
import time

from second_grasp_jax import io


def bench_one(num_envs: int, unroll: int, preset: str, env_name: str,
              extra: list[str]) -> dict:
  from second_grasp_jax import envs
  from second_grasp_jax.train import config, curves, ppo
  minib = 4 if num_envs < 256 else 32
  batch = max(num_envs // minib, 1) if num_envs >= 256 else num_envs
  per_step = batch * unroll * minib
  over = [f"ppo.num_envs={num_envs}", f"ppo.batch_size={batch}",
          f"ppo.num_minibatches={minib}", f"ppo.unroll_length={unroll}",
          f"ppo.num_timesteps={3 * per_step}", "train.num_checkpoints=3",
          "train.keep_checkpoints=1", *extra]
  cfg = config.load(preset, over)
  env = envs.load(env_name, config_overrides={
      "episode_length": int(cfg.ppo.episode_length)})
  with tempfile.TemporaryDirectory() as tmp:
    t0 = time.time()
    ppo.train(env, cfg, tmp, wrap_env_fn=envs.wrap_for_brax_training)
    wall = time.time() - t0
    recs = curves.read_jsonl(pathlib.Path(tmp) / "metrics.jsonl")
  epochs = [r for r in recs if "training/sps" in r]
  sps = sorted(r["training/sps"] for r in epochs[1:]) or [float("nan")]
  first = epochs[0]["time_s"] if epochs else float("nan")
  return {"num_envs": num_envs, "unroll_length": unroll,
          "env_steps_per_s": sps[len(sps) // 2], "first_epoch_s": first,
          "wall_s": round(wall, 1), "steps": 3 * per_step}


def main(argv=None) -> int:
  import jax
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true", help="8 envs, unroll 8 (CPU)")
  p.add_argument("--num-envs", type=int, nargs="*", default=None)
  p.add_argument("--unroll", type=int, default=20)
  p.add_argument("--preset", default="gpu")
  p.add_argument("--env", default="ShadowLift")
  p.add_argument("--set", dest="overrides", action="append", default=[])
  p.add_argument("--out-json", default=None,
                 help="default docs/results/train.json (--quick: runs/bench-quick/)")
  p.add_argument("--out-md", default=None, help="default docs/benchmarks/train.md")
  args = p.parse_args(argv)
  args.out_json = io.bench_output(args.out_json, "docs/results/train.json", args.quick)
  args.out_md = io.bench_output(args.out_md, "docs/benchmarks/train.md", args.quick)
  sizes = args.num_envs or ([8] if args.quick else [1024, 4096, 8192])
  unroll = 8 if args.quick else args.unroll
  extra = list(args.overrides)
  if args.quick:
    extra += ["network.policy_hidden_layer_sizes=(64, 64)",
              "network.value_hidden_layer_sizes=(64, 64)", "ppo.episode_length=48"]
  dev = jax.devices()[0]
  device = f"{dev.platform}: {dev.device_kind} x {jax.local_device_count()}"
  if dev.platform == "cpu":
    from second_grasp_jax.hardware import cpu_model  # pylint: disable=g-import-not-at-top
    device = f"cpu: {cpu_model()} x {jax.local_device_count()}"
  rows = []
  print(f"device: {device}")
  print("| num_envs | env steps / s | compile + first epoch (s) |")
  for n in sizes:
    r = bench_one(n, unroll, args.preset, args.env, extra)
    rows.append(r)
    print(f"| {n} | {r['env_steps_per_s']:.0f} | {r['first_epoch_s']:.1f} |",
          flush=True)
  bench = {"device": device, "rows": rows,
           "command": "python -m second_grasp_jax.train.bench "
                      + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))}
  out = pathlib.Path(args.out_json)
  old = io.read_json(out) if out.exists() else {}
  io.write_json(out, {**old, "bench": bench})
  from second_grasp_jax.train import report
  # the page's other sections (hand-written evidence) are kept
  if old.get("run_dir"):
    summary = {k: v for k, v in old.items() if k != "bench"}
    report.write_markdown(args.out_md, report.markdown(summary, bench))
  else:
    report.write_markdown(args.out_md, report.markdown_bench_only(bench))
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
