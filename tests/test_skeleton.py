"""The project installs as one package with the stage folders as subpackages."""

import os
import pathlib
import re
import subprocess
import sys

import pytest

from second_grasp_jax import compat
from second_grasp_jax import config as cfglib
from second_grasp_jax import io


def test_stage_packages_import_from_top_level_folders():
  import second_grasp_jax
  for name in ("contact", "ik", "envs", "train"):
    mod = getattr(second_grasp_jax, name)
    assert mod.__name__ == f"second_grasp_jax.{name}"
    assert mod.__file__.replace("\\", "/").split("/")[-2] == name


def test_cli_help_lists_every_stage():
  out = subprocess.run([sys.executable, "-m", "second_grasp_jax.cli", "--help"],
                       capture_output=True, text=True, check=True).stdout
  assert "second-grasp" in out


def test_overrides_apply_and_reject_unknown_keys():
  base = cfglib.locked({"ppo": {"num_envs": 8, "lr": 3e-4}, "hand": "shadow"})
  cfg = cfglib.apply_overrides(base, ["ppo.num_envs=16", "hand=allegro"])
  assert cfg.ppo.num_envs == 16 and cfg.hand == "allegro"
  assert base.ppo.num_envs == 8  # the base is not modified
  cfg = cfglib.apply_overrides(base, {"ppo.lr": 1})
  assert isinstance(cfg.ppo.lr, float)
  with pytest.raises(ValueError, match="ppo.num_env"):
    cfglib.apply_overrides(base, ["ppo.num_env=3"])
  with pytest.raises(ValueError, match="key=value"):
    cfglib.apply_overrides(base, ["ppo.num_envs"])
  assert cfglib.parse_overrides(["a=true", "b=False", "c=TRUE", "d=truthy"]) == {
      "a": True, "b": False, "c": True, "d": "truthy"}


def test_atomic_write_leaves_no_partial_file(tmp_path):
  target = tmp_path / "a" / "x.json"
  io.write_json(target, {"k": 1})
  assert io.read_json(target) == {"k": 1}
  with pytest.raises(RuntimeError):
    with io.atomic_path(target) as tmp:
      tmp.write_text("partial")
      raise RuntimeError("killed")
  assert io.read_json(target) == {"k": 1}
  assert sorted(p.name for p in target.parent.iterdir()) == ["x.json"]
  io.write_npz(tmp_path / "arr.npz", a=[1, 2])
  assert io.read_npz(tmp_path / "arr.npz")["a"].tolist() == [1, 2]


def test_a_non_editable_install_works_from_another_folder(tmp_path):
  """What a user of another JAX project gets from `pip install <repo>`: the
  stage folders as subpackages and the hand models' data files."""
  repo = pathlib.Path(__file__).resolve().parents[1]
  site = tmp_path / "site"
  build = subprocess.run(
      [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
       "--no-build-isolation", "--target", str(site), str(repo)],
      capture_output=True, text=True, cwd=tmp_path, timeout=300)
  assert build.returncode == 0, build.stderr[-2000:]
  script = (
      "import second_grasp_jax as s, pathlib\n"
      f"assert pathlib.Path(s.__file__).is_relative_to({str(site)!r}), s.__file__\n"
      "from second_grasp_jax import contact, ik, envs, train, hands\n"
      "from second_grasp_jax.ik import solver\n"
      "from second_grasp_jax.train import config\n"
      "assert callable(contact.run_sgcr) and callable(solver.batched_solver)\n"
      "assert envs.default_config('AllegroLift').hand == 'allegro'\n"
      "config.load('gpu')\n"
      "for h in ('shadow', 'allegro', 'leap'):\n"
      "  spec = hands.load(h)\n"
      "print('ok')\n")
  run = subprocess.run([sys.executable, "-c", script], capture_output=True,
                       text=True, cwd=tmp_path, timeout=300,
                       env={**os.environ, "PYTHONPATH": str(site)})
  assert run.returncode == 0 and run.stdout.strip().endswith("ok"), run.stderr[-3000:]


def test_quick_benchmarks_leave_the_published_figures_alone(tmp_path):
  assert io.bench_output(None, "docs/results/ik.json", quick=False) == \
      pathlib.Path("docs/results/ik.json")
  assert io.bench_output(None, "docs/results/ik.json", quick=True, root=tmp_path) \
      == tmp_path / "runs/bench-quick/results/ik.json"
  assert io.bench_output(None, "docs", quick=True) == pathlib.Path("runs/bench-quick")
  assert str(io.bench_output("x/ik.json", "docs/results/ik.json", quick=True)) == \
      "x/ik.json"
  # every benchmark's output flags resolve through bench_output (no docs/ default)
  repo = pathlib.Path(__file__).resolve().parents[1]
  for rel in ("second_grasp_jax/objects/bench.py", "contact/render_bench.py",
              "contact/bench.py", "ik/bench.py", "envs/bench.py", "train/bench.py"):
    src = (repo / rel).read_text()
    assert "bench_output(" in src, rel
    assert not re.search(r'default=[^,)]*docs', src), rel


def test_the_cpu_cholesky_flag_is_added_only_where_it_is_known():
  env = {}
  assert compat.avoid_cpu_lapack_deadlock(env, "0.10.2")
  assert env["XLA_FLAGS"] == compat.CPU_SCHEDULER_FLAG
  assert not compat.avoid_cpu_lapack_deadlock(env, "0.10.2")  # idempotent
  assert env["XLA_FLAGS"] == compat.CPU_SCHEDULER_FLAG
  env = {"XLA_FLAGS": " --xla_force_host_platform_device_count=2 "}
  compat.avoid_cpu_lapack_deadlock(env, "0.10.2")
  assert env["XLA_FLAGS"] == ("--xla_force_host_platform_device_count=2 "
                              + compat.CPU_SCHEDULER_FLAG)
  env = {"XLA_FLAGS": "  "}
  compat.avoid_cpu_lapack_deadlock(env, "0.10.2")
  assert env["XLA_FLAGS"] == compat.CPU_SCHEDULER_FLAG
  # the user's own setting wins, with a value or without (XLA reads that as true)
  for own in ("--xla_cpu_enable_concurrency_optimized_scheduler=true",
              "--xla_cpu_enable_concurrency_optimized_scheduler"):
    env = {"XLA_FLAGS": own}
    assert not compat.avoid_cpu_lapack_deadlock(env, "0.10.2") and env["XLA_FLAGS"] == own
  # XLA reads an XLA_FLAGS that does not start with "-" as a flag file's path
  env = {"XLA_FLAGS": "/tmp/xla_flags.txt"}
  assert not compat.avoid_cpu_lapack_deadlock(env, "0.10.2")
  assert env["XLA_FLAGS"] == "/tmp/xla_flags.txt"
  # other jaxlibs were not checked, and XLA aborts on a flag it does not know
  for version in ("0.11.2", "0.9.2", ""):
    env = {}
    assert not compat.avoid_cpu_lapack_deadlock(env, version) and env == {}


def test_concurrent_batched_choleskies_finish_after_importing_the_package():
  """jaxlib 0.10.2 on the 2-core box: this program never returned without the
  flag (7 of 7 runs, 4 of them of an earlier copy) and returned in 0.9 s with it (3 of 3;
  docs/results/cpu-2026-12-18e-cholesky-deadlock/)."""
  repo = pathlib.Path(__file__).resolve().parents[1]
  # on the CPU backend, whatever the caller's JAX_PLATFORMS
  env = {**{k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}, "JAX_PLATFORMS": "cpu"}
  try:  # on two CPUs: the hang needs a pool no larger than the Choleskies at once
    run = subprocess.run(
        [sys.executable, str(repo / "scripts/cpu_cholesky_deadlock.py"), "--apply-fix",
         "--cpus", "2", "--calls", "5"], capture_output=True, text=True, timeout=180,
        env=env)
  except subprocess.TimeoutExpired:
    pytest.fail("the batched Choleskies deadlocked: the XLA flag did not help or was not set")
  assert run.returncode == 0 and "done: 5 calls" in run.stdout, run.stderr[-2000:]
  flags = subprocess.run([sys.executable, "-c", "import os, second_grasp_jax; "
                          "print(os.environ.get('XLA_FLAGS', ''))"],
                         capture_output=True, text=True, check=True, env=env,
                         timeout=120).stdout
  if compat._jaxlib_version().startswith("0.10."):  # pylint: disable=protected-access
    assert compat.CPU_SCHEDULER_FLAG in flags
  else:
    assert compat.CPU_SCHEDULER_FLAG not in flags
