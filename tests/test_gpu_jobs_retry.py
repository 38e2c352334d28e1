"""`scripts/gpu_jobs.sh train` resumes a run that ran out of device memory.

The pipeline is replaced by a fake `python3` on PATH that plays a scripted
sequence of attempts (exit code, message, whether it writes a checkpoint), so
the retry rule is checked without a GPU or JAX.
"""

import os
import pathlib
import shutil
import subprocess
import tarfile
import time

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]

FAKE_PYTHON = """#!/usr/bin/env bash
# attempt N plays line N of $PLAN: "RC CHECKPOINT MESSAGE..."
echo "$*" >> "$CALLS"
n=$(wc -l < "$CALLS")
read -r rc ckpt msg < <(sed -n "${n}p" "$PLAN")
if [ "$ckpt" = 1 ]; then touch "$RUN/train/checkpoints/step_$(printf %012d "$n").json"; fi
echo "$msg"
exit "$rc"
"""


FAKE_NVIDIA_SMI = """#!/usr/bin/env bash
echo "timestamp, index, memory.used [MiB], memory.total [MiB]"
while :; do echo "now, 0, 100 MiB, 80000 MiB"; sleep 0.2; done
"""


def _fake_job_dir(tmp_path, python: str, nvidia_smi: bool = False):
  """A copy of the script beside a fake `python3` (and `nvidia-smi`) on a PATH
  of its own, and an empty run folder; returns (env, run)."""
  if shutil.which("bash") is None or shutil.which("timeout") is None:
    pytest.skip("needs bash and coreutils timeout")
  (tmp_path / "scripts").mkdir()
  shutil.copy(REPO / "scripts" / "gpu_jobs.sh", tmp_path / "scripts")
  bin_dir = tmp_path / "bin"
  bin_dir.mkdir()
  fakes = {"python3": python, **({"nvidia-smi": FAKE_NVIDIA_SMI} if nvidia_smi else {})}
  for name, text in fakes.items():
    (bin_dir / name).write_text(text)
    (bin_dir / name).chmod(0o755)
  run = tmp_path / "runs" / "x"
  (run / "train" / "checkpoints").mkdir(parents=True)
  env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", RUN=str(run),
             OUT=str(tmp_path / "out"))
  return env, run


def _train_job(tmp_path, env):
  subprocess.run(["bash", "scripts/gpu_jobs.sh", "train", "--until", "train"],
                 cwd=tmp_path, env=env, check=False, capture_output=True, text=True,
                 timeout=60)


def _run_train(tmp_path, plan: list[str], nvidia_smi: bool = False) -> list[str]:
  """Runs the train job with the fake pipeline (and a fake `nvidia-smi` when
  asked); returns the argument lines of each attempt."""
  env, _ = _fake_job_dir(tmp_path, FAKE_PYTHON, nvidia_smi)
  (tmp_path / "plan").write_text("\n".join(plan) + "\n")
  env.update(TRAIN_S="300", PLAN=str(tmp_path / "plan"), CALLS=str(tmp_path / "calls"))
  _train_job(tmp_path, env)
  return (tmp_path / "calls").read_text().splitlines()


def test_out_of_memory_after_a_checkpoint_resumes(tmp_path):
  calls = _run_train(tmp_path, [
      "1 1 RuntimeError: Failed to allocate 631242752 bytes on device 'cuda:0'",
      "0 1 done"])
  assert len(calls) == 2
  assert "--resume" not in calls[0].split()
  assert calls[1].split()[-1] == "--resume"


def test_out_of_memory_without_progress_stops(tmp_path):
  calls = _run_train(tmp_path, [
      "1 1 Failed to allocate",
      "1 0 Failed to allocate",  # no new checkpoint: a retry would loop
      "0 1 never reached"])
  assert len(calls) == 2


def test_other_failures_are_not_retried(tmp_path):
  calls = _run_train(tmp_path, ["1 1 ValueError: bad config", "0 1 never reached"])
  assert len(calls) == 1


def test_retries_are_bounded(tmp_path):
  calls = _run_train(tmp_path, ["1 1 Failed to allocate"] * 6)
  assert len(calls) == 4


def test_gpu_memory_is_logged_and_the_logger_stopped(tmp_path):
  calls = _run_train(tmp_path, ["0 1 done"], nvidia_smi=True)
  assert len(calls) == 1
  log = (tmp_path / "out" / "gpu_mem.csv").read_text().splitlines()
  assert log and log[0].startswith("timestamp")
  if shutil.which("pgrep"):
    ps = subprocess.run(["pgrep", "-f", str(tmp_path / "bin" / "nvidia-smi")],
                        capture_output=True, text=True, check=False)
    assert ps.stdout.strip() == ""  # killed when the job ended


STUBBORN_PYTHON = """#!/usr/bin/env bash
# writes a checkpoint, then ignores SIGTERM (as a process inside a CUDA call can)
touch "$RUN/train/checkpoints/step_000000000001.json" "$RUN/train/checkpoints/step_000000000001.npz"
trap '' TERM
sleep 120
"""


def test_a_pipeline_that_ignores_sigterm_is_killed_and_its_checkpoint_returned(tmp_path):
  """TRAIN_S bounds the whole job, the checkpoint tar included, so a call of
  TRAIN_S plus a few seconds gets train_state.tgz back."""
  env, _ = _fake_job_dir(tmp_path, STUBBORN_PYTHON)
  env["TRAIN_S"] = "24"
  start = time.monotonic()
  _train_job(tmp_path, env)
  elapsed = time.monotonic() - start
  # 4 s for the pipeline, then SIGTERM (ignored) and SIGKILL 10 s later
  assert elapsed < 24, elapsed
  with tarfile.open(tmp_path / "out" / "train_state.tgz") as tar:
    assert "./train/checkpoints/step_000000000001.json" in tar.getnames()
