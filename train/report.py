"""Training results of a run folder -> RUN_DIR/report/train.{json,md}.

    python -m second_grasp_jax.train.report runs/gpu           # runs/gpu/report/
    python -m second_grasp_jax.train.report runs/gpu --out-json docs/results/train.json \
        --out-md docs/benchmarks/train.md                      # publish the run

Reads `train/metrics.jsonl` (the training curve: wall time, env steps, the
training success rate), `train/policy/policy.json` (device, steps) and
`eval/eval.json` (final metrics), and writes

    {"gpu": name, "minutes_to_gsr90": m, "minutes_to_gsr95": m,
     "env_steps_per_s": n, "final": {"train": {"gsr": g},
     "seen": {"gsr", "msad_cm", "isr", "sd"}, "unseen": {...}}, ...}

`minutes_to_gsr*` is wall time from the start of training (compile included,
summed over resumed segments) until the training-episode success rate (the
env's 20-step rule) first reaches 90 / 95 %; null when it never did.
The JSON's `bench` key (train/bench.py's) is kept; every other key is
rewritten for this run, so hand-added ones (the `evaluations` list of earlier
budgets, `minutes_to_gsr_note`) are the writer's to add again (they are named
on stderr). On an existing Markdown page only the generated head and sections
are replaced; its other `## ` sections stay (`merge_markdown`).
"""

from __future__ import annotations

import argparse
import math
import pathlib
import statistics
import sys
from typing import Any

from second_grasp_jax import io
from second_grasp_jax.train import curves


def minutes_to(records: list[dict], threshold: float,
               key: str = "episode/success_rate") -> float | None:
  for r in records:
    if r.get(key, -1.0) >= threshold:
      return round(r["time_s"] / 60.0, 2)
  return None


def steps_per_second(records: list[dict]) -> float | None:
  """Median Brax epoch throughput, first epoch (compile) excluded."""
  sps = [r["training/sps"] for r in records if "training/sps" in r]
  if len(sps) > 1:
    sps = sps[1:]
  return round(statistics.median(sps), 1) if sps else None


def _local_hardware(device: str | None) -> str | None:
  """For exports older than the `hardware` field: CPU runs are reported where
  they ran (this machine); a GPU name stays as recorded."""
  if device != "cpu":
    return device
  from second_grasp_jax.hardware import cpu_description  # pylint: disable=g-import-not-at-top
  return cpu_description()


def _value(split: dict | None, key: str):
  if split is None:
    return None
  v = split["overall"][key]["value"]
  return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def summarize_run(run_dir: io.PathLike) -> dict[str, Any]:
  run_dir = pathlib.Path(run_dir)
  records = curves.read_jsonl(run_dir / "train" / "metrics.jsonl")
  policy_meta = run_dir / "train" / "policy" / "policy.json"
  meta = io.read_json(policy_meta) if policy_meta.exists() else {}
  ev_path = run_dir / "eval" / "eval.json"
  ev = io.read_json(ev_path) if ev_path.exists() else {"splits": {}}
  splits = ev["splits"]

  def final(name):
    s = splits.get(name)
    return {"gsr": _value(s, "gsr"), "gsr_latched": _value(s, "gsr_latched"),
            "msad_cm": _value(s, "msad_cm"), "isr": _value(s, "isr"),
            "sd": _value(s, "sd"), "episodes": s["overall"]["episodes"] if s else 0}

  total_time = records[-1]["time_s"] if records else None
  return {
      "gpu": meta.get("device"),
      "num_devices": meta.get("num_devices"),
      "run_dir": str(run_dir),
      "config": meta.get("config", {}).get("name"),
      "git_revision": meta.get("git_revision"),
      "env_steps": meta.get("num_steps"),
      "minutes_to_gsr90": minutes_to(records, 0.90),
      "minutes_to_gsr95": minutes_to(records, 0.95),
      "env_steps_per_s": steps_per_second(records),
      "train_minutes_total": round(total_time / 60.0, 2) if total_time else None,
      "hardware": meta.get("hardware") or _local_hardware(meta.get("device")),
      "final": {"train": final("train"),
                "seen": final("test_seen"), "unseen": final("test_unseen")},
      "success_rule": "object within 5 cm of the goal for 20 consecutive steps "
                      "(gsr_latched: any single step)",
  }


def _fmt(v, scale=1.0, digits=1):
  return "n/a" if v is None else f"{scale * v:.{digits}f}"


def markdown(summary: dict[str, Any], bench: dict[str, Any] | None) -> str:
  s = summary
  lines = ["# Training (Brax PPO teacher)\n",
           f"Run `{s['run_dir']}` (config `{s['config']}`, git {s['git_revision']}), "
           f"device: {s.get('hardware') or s['gpu']} x {s['num_devices']}. Numbers "
           "produced by `python -m second_grasp_jax.train.report` from the run's "
           "logs.\n", *([s["note"] + "\n"] if s.get("note") else []),
           "| metric | value |", "|---|---|",
           f"| env steps trained | {s['env_steps']} |",
           f"| env steps / s (PPO incl. learning, median epoch) | {_fmt(s['env_steps_per_s'], digits=0)} |",
           f"| training wall time (min) | {_fmt(s['train_minutes_total'], digits=2)} |",
           f"| minutes to training GSR 90 % | {_fmt(s['minutes_to_gsr90'], digits=2)} |",
           f"| minutes to training GSR 95 % | {_fmt(s['minutes_to_gsr95'], digits=2)} |",
           "", "| split | GSR % | GSR % (latched) | mSAD cm | ISR % | SD |",
           "|---|---|---|---|---|---|"]
  f = s["final"]
  for name, d in (("train", f["train"]), ("test_seen", f["seen"]),
                  ("test_unseen", f["unseen"])):
    lines.append(f"| {name} | {_fmt(d.get('gsr'), 100)} | "
                 f"{_fmt(d.get('gsr_latched'), 100)} | {_fmt(d.get('msad_cm'), 1, 2)} | "
                 f"{_fmt(d.get('isr'), 100)} | {_fmt(d.get('sd'), 1, 2)} |")
  lines.append("\nGSR: the paper's rule (5 cm of the goal for 20 consecutive "
               "steps); latched: within 5 cm on any step (UniDexGrasp's code).")
  if bench:
    lines += _bench_lines(bench)
  abl = pathlib.Path(s["run_dir"]) / "eval" / "ablation.md"
  if abl.exists():
    lines += ["\n## Ablation\n", abl.read_text()]
  return "\n".join(lines) + "\n"


def _bench_lines(bench: dict[str, Any]) -> list[str]:
  lines = ["\n## PPO throughput (train/bench.py)\n",
           f"Device: {bench.get('device')}; command: `{bench.get('command')}`\n",
           "| num_envs | env steps / s (incl. learning) | compile + first epoch (s) |",
           "|---|---|---|"]
  for r in bench.get("rows", []):
    lines.append(f"| {r['num_envs']} | {_fmt(r['env_steps_per_s'], digits=0)} | "
                 f"{_fmt(r['first_epoch_s'], digits=1)} |")
  return lines


def markdown_bench_only(bench: dict[str, Any]) -> str:
  return "\n".join(["# Training (Brax PPO teacher)\n",
                    "No training run has been reported yet "
                    "(`python -m second_grasp_jax.train.report RUN_DIR`)."]
                   + _bench_lines(bench)) + "\n"


def _sections(text: str) -> tuple[str, list[tuple[str, str]]]:
  """(the text before the first `## ` heading, [(heading line, section text)])."""
  head, sections, heading, body = [], [], None, []
  for line in text.splitlines(keepends=True):
    if line.startswith("## "):
      if heading is not None:
        sections.append((heading, "".join(body)))
      heading, body = line.rstrip("\n"), [line]
    elif heading is None:
      head.append(line)
    else:
      body.append(line)
  if heading is not None:
    sections.append((heading, "".join(body)))
  return "".join(head), sections


def merge_markdown(generated: str, existing: str) -> str:
  """`generated` with the existing page's other `## ` sections kept.

  The generated head (title, run, tables) replaces the old head; a generated
  section replaces the old one of the same heading in place; the old page's
  other sections (hand-written evidence) stay, in their order, and generated
  sections the page did not have go last.
  """
  new_head, new_sections = _sections(generated)
  _, old_sections = _sections(existing)
  new_by_heading = dict(new_sections)
  out = [new_head]
  for heading, body in old_sections:
    out.append(new_by_heading.pop(heading, body))
  out += [body for heading, body in new_sections if heading in new_by_heading]
  return "".join(part if part.endswith("\n") else part + "\n" for part in out)


def write_markdown(out_md: io.PathLike, generated: str) -> None:
  """Writes `generated` to `out_md` atomically, keeping the page's other sections."""
  out_md = pathlib.Path(out_md)
  existing = out_md.read_text() if out_md.exists() else ""
  io.write_text(out_md, merge_markdown(generated, existing))


def write(run_dir: io.PathLike, out_json: io.PathLike, out_md: io.PathLike,
          note: str = "") -> dict:
  """The run's summary to `out_json` (its `bench` key kept, any other old key
  dropped and named on stderr) and `out_md` (`merge_markdown`)."""
  summary = summarize_run(run_dir)
  if note:
    summary["note"] = note
  out_json = pathlib.Path(out_json)
  old = io.read_json(out_json) if out_json.exists() else {}
  dropped = sorted(k for k in old if k != "bench" and k not in summary)
  if dropped:
    # keys written by hand for an earlier run (its evaluations, notes) do not
    # describe this one
    print(f"report: {out_json}: dropping the earlier run's keys {dropped}",
          file=sys.stderr)
  merged = {**{k: v for k, v in old.items() if k == "bench"}, **summary}
  io.write_json(out_json, merged)
  write_markdown(out_md, markdown(summary, merged.get("bench")))
  return merged


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir")
  p.add_argument("--out-json", default=None,
                 help="default RUN_DIR/report/train.json; docs/results/train.json "
                      "publishes the run")
  p.add_argument("--out-md", default=None,
                 help="default RUN_DIR/report/train.md; on an existing page "
                      "(docs/benchmarks/train.md) only the generated parts are "
                      "replaced")
  p.add_argument("--note", default="", help="a sentence for the Markdown (e.g. "
                 "the measured `time make train`)")
  args = p.parse_args(argv)
  report_dir = pathlib.Path(args.run_dir) / "report"
  out_json = args.out_json or report_dir / "train.json"
  out_md = args.out_md or report_dir / "train.md"
  write(args.run_dir, out_json, out_md, note=args.note)
  print(io.read_json(out_json))
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
