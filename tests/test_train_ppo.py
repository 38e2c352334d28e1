"""PPO on the stand-in env: checkpoints, kill + resume, export + loader."""

import os
import sys

import jax
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from train_standin import StandInGraspEnv  # noqa: E402

from second_grasp_jax.train import checkpoint, config, ppo  # noqa: E402
from second_grasp_jax.train import policy as policy_lib  # noqa: E402

OVERRIDES = ["ppo.num_timesteps=1536", "ppo.episode_length=16", "ppo.num_envs=8",
             "ppo.batch_size=8", "ppo.num_minibatches=4", "ppo.unroll_length=8",
             "train.num_checkpoints=3", "train.keep_checkpoints=2",
             "network.policy_hidden_layer_sizes=(16, 16)",
             "network.value_hidden_layer_sizes=(16,)"]


class Killed(Exception):
  """Stands for SIGKILL: raised right after the first checkpoint is on disk."""


@pytest.fixture(scope="session")
def killed_and_resumed(tmp_path_factory):
  out = tmp_path_factory.mktemp("ppo_run")
  cfg = config.load("cpu-smoke", OVERRIDES)
  env = StandInGraspEnv()

  def kill(step):
    raise Killed(step)

  with pytest.raises(Killed):
    ppo.train(env, cfg, out, fingerprint="fp", on_checkpoint=kill)
  meta, npz = checkpoint.latest(out / "checkpoints")
  obs_shapes, act = ppo.observation_shapes(env)
  saved = checkpoint.load(npz, ppo.param_template(cfg, obs_shapes, act))
  after_kill = (meta, saved)
  segment_starts = []
  result = ppo.train(env, cfg, out, fingerprint="fp",
                     policy_params_hook=lambda step, p: segment_starts.append((step, p)))
  return cfg, env, out, after_kill, segment_starts, result


def test_kill_leaves_a_whole_checkpoint(killed_and_resumed):
  cfg, _, out, after_kill, _, _ = killed_and_resumed
  meta, saved = after_kill
  steps_per_epoch, _ = ppo.epoch_plan(cfg)
  assert meta["step"] == steps_per_epoch > 0
  assert meta["fingerprint"] == "fp" and meta["git_revision"]
  assert meta["config"]["ppo"]["num_envs"] == 8
  assert len(jax.tree_util.tree_leaves(saved)) > 4


def test_resume_restores_saved_params_and_continues_the_step_count(killed_and_resumed):
  cfg, env, out, after_kill, segment_starts, result = killed_and_resumed
  meta, saved = after_kill
  step0, params0 = segment_starts[0]
  assert step0 == meta["step"]  # the resumed segment starts at the checkpoint
  for a, b in zip(jax.tree_util.tree_leaves(saved), jax.tree_util.tree_leaves(params0)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  # The normaliser was restored too: it has counted the first segment's steps.
  assert float(np.asarray(params0[0].count.lo)) > 0
  steps_per_epoch, n = ppo.epoch_plan(cfg)
  assert checkpoint.list_steps(out / "checkpoints") == [
      (n - 1) * steps_per_epoch, n * steps_per_epoch]  # keep=2 pruned the oldest
  assert result.num_steps == n * steps_per_epoch
  steps = [int(line.split('"step": ')[1].split(",")[0])
           for line in (out / "metrics.jsonl").read_text().splitlines()]
  assert steps == sorted(steps) and steps[-1] == n * steps_per_epoch
  assert (out / "curves.png").stat().st_size > 0
  assert any((out / "tb").iterdir())


def test_resume_of_a_finished_run_trains_nothing(killed_and_resumed):
  cfg, env, out, _, _, result = killed_and_resumed
  again = ppo.train(env, cfg, out, fingerprint="fp")
  for a, b in zip(jax.tree_util.tree_leaves(result.params),
                  jax.tree_util.tree_leaves(again.params)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_exported_policy_acts_like_the_training_policy(killed_and_resumed):
  cfg, env, out, _, _, result = killed_and_resumed
  loaded = policy_lib.load_policy(out / "policy")
  assert "brax" not in policy_lib.__dict__  # the loader is training-free
  states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(3), 5))
  brax_policy = result.make_policy(result.params, deterministic=True)
  expected, _ = brax_policy(states.obs, jax.random.PRNGKey(0))
  np.testing.assert_allclose(np.asarray(loaded(states.obs)), np.asarray(expected),
                             rtol=1e-5, atol=1e-6)
  assert loaded.meta["obs_key"] == "state"
  assert loaded.meta["action_size"] == env.action_size
  with pytest.raises(ValueError, match="privileged"):
    loaded({"privileged": states.obs["state"]})


def test_loader_runs_in_a_process_without_training_code(killed_and_resumed):
  import subprocess
  _, _, out, _, _, _ = killed_and_resumed
  code = ("import sys, numpy as np; sys.modules['brax'] = None; "
          "from second_grasp_jax.train import policy; "
          f"p = policy.load_policy({str(out / 'policy')!r}); "
          "print(p(np.zeros((2, p.meta['obs_size']), np.float32)).shape)")
  res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "JAX_PLATFORMS": "cpu"}, timeout=120)
  assert res.returncode == 0, res.stderr
  assert "(2, 6)" in res.stdout


def test_only_checkpoints_of_the_same_run_are_resumed(killed_and_resumed):
  cfg, _, out, _, _, _ = killed_and_resumed
  steps_per_epoch, _ = ppo.epoch_plan(cfg)
  ckpts = out / "checkpoints"
  assert ppo.resumable_checkpoint(ckpts, "fp", steps_per_epoch) is not None
  assert ppo.resumable_checkpoint(ckpts, "other", steps_per_epoch) is None
  assert ppo.resumable_checkpoint(ckpts, "fp", 2 * steps_per_epoch) is None


def test_init_from_starts_a_fresh_run_from_another_runs_checkpoint(killed_and_resumed,
                                                                    tmp_path):
  cfg, env, out, _, _, _ = killed_and_resumed
  npz = checkpoint.resolve(out)  # a run folder resolves to its newest checkpoint
  assert npz == checkpoint.latest(out / "checkpoints")[1]
  obs_shapes, act = ppo.observation_shapes(env)
  source = checkpoint.load(npz, ppo.param_template(cfg, obs_shapes, act))
  tuned_cfg = config.load("cpu-smoke", OVERRIDES + [f"train.init_from={str(out)!r}"])
  starts = []
  tuned = ppo.train(env, tuned_cfg, tmp_path, fingerprint="tuned",
                    policy_params_hook=lambda step, p: starts.append((step, p)))
  step0, params0 = starts[0]
  assert step0 == 0  # a run of its own: its step count and schedule start at 0
  for a, b in zip(jax.tree_util.tree_leaves(source), jax.tree_util.tree_leaves(params0)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  steps_per_epoch, n = ppo.epoch_plan(tuned_cfg)
  assert tuned.num_steps == n * steps_per_epoch
  assert checkpoint.list_steps(tmp_path / "checkpoints")[-1] == n * steps_per_epoch
  import json
  from second_grasp_jax import io
  record = {"path": str(npz), "sha256": io.file_sha256(npz)}
  assert json.loads((tmp_path / "policy" / "policy.json").read_text())["init_from"] == record
  assert checkpoint.latest(tmp_path / "checkpoints")[0]["init_from"] == record
  # Rerun: the run's own checkpoint wins over init_from, and keeps the record.
  again = ppo.train(env, tuned_cfg, tmp_path, fingerprint="tuned")
  assert again.num_steps == n * steps_per_epoch
  for a, b in zip(jax.tree_util.tree_leaves(tuned.params),
                  jax.tree_util.tree_leaves(again.params)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  assert json.loads((tmp_path / "policy" / "policy.json").read_text())["init_from"] == record


def test_init_from_an_exported_policy_acts_like_it_and_starts_the_value_fresh(
    killed_and_resumed, tmp_path):
  import json
  import shutil
  cfg, env, out, _, _, result = killed_and_resumed
  export = tmp_path / "export"
  shutil.copytree(out / "policy", export)
  meta = json.loads((export / "policy.json").read_text())
  meta["obs_layout"] = {"state": [["s", 0, 11]]}
  (export / "policy.json").write_text(json.dumps(meta))
  assert checkpoint.resolve(export) == export / "policy.npz"
  # The critic's vector starts with the actor's, then 3 values of its own.
  layout = {"state": [("s", 0, 11)],
            "privileged_state": [("s", 0, 11), ("target", 11, 14)]}
  tuned_cfg = config.load("cpu-smoke", OVERRIDES + [f"train.init_from={str(export)!r}"])
  starts = []
  ppo.train(env, tuned_cfg, tmp_path / "run", fingerprint="ft", obs_layout=layout,
            policy_params_hook=lambda step, p: starts.append((step, p)))
  step0, params0 = starts[0]
  assert step0 == 0
  states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(4), 5))
  expected = policy_lib.load_policy(export)(states.obs)
  got, _ = result.make_policy(params0, deterministic=True)(states.obs,
                                                          jax.random.PRNGKey(0))
  np.testing.assert_allclose(np.asarray(got), np.asarray(expected), rtol=1e-5, atol=1e-6)
  norm = params0[0]
  critic_mean = np.asarray(norm.mean["privileged_state"])
  critic_std = np.asarray(norm.std["privileged_state"])
  np.testing.assert_array_equal(critic_mean[:11], np.asarray(norm.mean["state"]))
  np.testing.assert_array_equal(critic_std[:11], np.asarray(norm.std["state"]))
  assert np.all(critic_mean[11:] == 0) and np.all(critic_std[11:] == 1)
  # The statistics weigh as many samples as the exporting run trained.
  assert int(norm.count.to_numpy()) == meta["num_steps"] > 0
  np.testing.assert_allclose(np.asarray(norm.summed_variance["state"]),
                             np.asarray(norm.std["state"]) ** 2 * meta["num_steps"],
                             rtol=1e-5)
  obs_shapes, act = ppo.observation_shapes(env)
  fresh_value = ppo.param_template(tuned_cfg, obs_shapes, act)[2]
  for a, b in zip(jax.tree_util.tree_leaves(fresh_value),
                  jax.tree_util.tree_leaves(params0[2])):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  with pytest.raises(ValueError, match="init_from.*layers"):
    wider = config.load("cpu-smoke", OVERRIDES + [
        "network.policy_hidden_layer_sizes=(16, 16, 16)",
        f"train.init_from={str(export)!r}"])
    ppo.initial_params(wider, ppo.param_template(wider, obs_shapes, act))


def test_init_from_names_a_missing_or_mismatched_checkpoint(killed_and_resumed, tmp_path):
  cfg, env, out, _, _, _ = killed_and_resumed
  with pytest.raises(FileNotFoundError, match="no checkpoint"):
    checkpoint.resolve(tmp_path)
  with pytest.raises(FileNotFoundError, match="step_"):
    checkpoint.resolve(out / "config.json")
  wider = config.load("cpu-smoke", OVERRIDES + [
      "network.policy_hidden_layer_sizes=(32, 16)", f"train.init_from={str(out)!r}"])
  obs_shapes, act = ppo.observation_shapes(env)
  with pytest.raises(ValueError, match="init_from.*shape"):
    ppo.initial_params(wider, ppo.param_template(wider, obs_shapes, act))
  assert ppo.initial_params(cfg, ppo.param_template(cfg, obs_shapes, act)) == (None, None)


def test_brax_kwargs_come_from_the_config_in_one_place():
  cfg = config.load("gpu", ["ppo.num_envs=4096", "network.activation=elu"])
  kw = ppo.brax_kwargs(cfg)
  import inspect
  from brax.training.agents.ppo import train as brax_train
  accepted = set(inspect.signature(brax_train.train).parameters)
  assert set(kw) <= accepted, set(kw) - accepted
  assert kw["num_envs"] == 4096 and kw["normalize_observations"]
  net = kw["network_factory"]
  assert net.keywords["policy_obs_key"] == "state"
  assert net.keywords["value_obs_key"] == "privileged_state"
  steps, n = ppo.epoch_plan(cfg)
  assert steps * n >= cfg.ppo.num_timesteps and n == cfg.train.num_checkpoints
  assert steps % ppo.env_steps_per_training_step(cfg.ppo) == 0


def test_success_event_turns_a_sticky_flag_into_a_rate():
  import jax.numpy as jnp
  from brax.envs import base

  class Scripted:  # success follows a script: off, on, on (sticky), off (reset)
    script = jnp.array([0.0, 1.0, 1.0, 0.0, 1.0])

    def reset(self, rng):
      return base.State(pipeline_state=jnp.zeros(()), obs=jnp.zeros(1),
                        reward=jnp.zeros(()), done=jnp.zeros(()),
                        metrics={"success": jnp.zeros(())}, info={})

    def step(self, state, action):
      t = state.pipeline_state.astype(int)
      return state.replace(pipeline_state=state.pipeline_state + 1,
                           metrics={"success": self.script[t]})

  env = ppo.with_success_event(Scripted(), "success")
  assert isinstance(env, ppo.SuccessEventEnv)
  state = env.reset(jax.random.PRNGKey(0))
  assert float(state.metrics["success_event"]) == 0.0
  events = []
  for _ in range(5):
    state = env.step(state, None)
    events.append(float(state.metrics["success_event"]))
  assert events == [0.0, 1.0, 0.0, 0.0, 1.0]
  assert ppo.with_success_event(StandInGraspEnv(), "nope").__class__ is StandInGraspEnv


def test_evaluate_writes_reports_per_split_category_and_intent(killed_and_resumed, tmp_path):
  from second_grasp_jax import io
  from second_grasp_jax.train import evaluate
  cfg, env, out, _, _, _ = killed_and_resumed
  cats = {0: "mug", 1: "mug", 2: "bottle", 3: "kettle"}

  def make_env(split):
    if split == "test_unseen":
      raise ValueError("no objects in this split")
    return env

  rep = evaluate.evaluate(out / "policy", make_env, cfg, tmp_path, num_episodes=12,
                          categories=cats, intents={(0, 1): "handle"})
  assert set(rep["splits"]) == {"train", "test_seen"}
  assert rep["skipped"][0]["split"] == "test_unseen"
  overall = rep["splits"]["train"]["overall"]
  assert overall["episodes"] == 12 * len(cfg.eval.seeds)
  episodes = io.read_npz(tmp_path / "episodes_train.npz")
  assert episodes["success"].shape == (overall["episodes"],)
  assert overall["gsr"]["value"] == pytest.approx(episodes["success"].mean())
  per_cat = rep["splits"]["train"]["per_category"]
  assert sum(c["episodes"] for c in per_cat.values()) == overall["episodes"]
  assert set(per_cat) <= {"mug", "bottle", "kettle"}
  md = (tmp_path / "eval.md").read_text()
  assert "| train |" in md and "per category" in md
  shares = overall["outcomes"]
  assert sum(shares.values()) == pytest.approx(1.0)
  assert shares["success"] == pytest.approx(overall["gsr"]["value"])
  assert episodes["outcome"].shape == episodes["success"].shape
  assert "where episodes stopped" in md
  assert io.read_json(tmp_path / "eval.json")["splits"]["train"]["overall"]["episodes"] == 12


def test_an_interrupted_evaluation_resumes_at_its_first_unfinished_batch(
    killed_and_resumed, tmp_path, monkeypatch):
  from second_grasp_jax import io
  from second_grasp_jax.train import evaluate
  cfg, env, out, _, _, _ = killed_and_resumed
  cfg = config.load("cpu-smoke", OVERRIDES + ["eval.max_envs=4", "eval.seeds=(0, 1)"])
  whole = evaluate.evaluate(out / "policy", lambda split: env, cfg, tmp_path / "a",
                            num_episodes=12, splits=("train",))
  assert not (tmp_path / "a" / evaluate.BATCHES).exists()
  run_batch, calls = evaluate._run_batch, []

  def interrupted(*args):
    if len(calls) == 4:
      raise KeyboardInterrupt
    calls.append(1)
    return run_batch(*args)
  monkeypatch.setattr(evaluate, "_run_batch", interrupted)
  with pytest.raises(KeyboardInterrupt):
    evaluate.evaluate(out / "policy", lambda split: env, cfg, tmp_path / "b",
                      num_episodes=12, splits=("train",))
  assert len(list((tmp_path / "b" / evaluate.BATCHES).glob("*.npz"))) == 4
  calls.clear()
  monkeypatch.setattr(evaluate, "_run_batch", lambda *a: calls.append(1) or run_batch(*a))
  resumed = evaluate.evaluate(out / "policy", lambda split: env, cfg, tmp_path / "b",
                              num_episodes=12, splits=("train",))
  assert len(calls) == 6 - 4  # 2 seeds x 3 batches of 4, 4 kept
  for k, v in io.read_npz(tmp_path / "a" / "episodes_train.npz").items():
    np.testing.assert_array_equal(v, io.read_npz(tmp_path / "b" / "episodes_train.npz")[k])
  assert resumed["splits"] == whole["splits"]
  # batches kept under other eval settings are not reused (seed 0's files
  # have the same names, not the same key)
  monkeypatch.setattr(evaluate, "_run_batch", interrupted)
  calls.clear()
  with pytest.raises(KeyboardInterrupt):
    evaluate.evaluate(out / "policy", lambda split: env, cfg, tmp_path / "c",
                      num_episodes=12, splits=("train",))
  calls.clear()
  monkeypatch.setattr(evaluate, "_run_batch", lambda *a: calls.append(1) or run_batch(*a))
  evaluate.evaluate(out / "policy", lambda split: env, config.load(
      "cpu-smoke", OVERRIDES + ["eval.max_envs=4", "eval.seeds=(0, 2)"]),
      tmp_path / "c", num_episodes=12, splits=("train",))
  assert len(calls) == 6


def test_time_budget_stops_at_a_checkpoint_and_exports_it(tmp_path):
  import json
  cfg = config.load("cpu-smoke", OVERRIDES + ["train.max_minutes=1e-6"])
  env = StandInGraspEnv()
  result = ppo.train(env, cfg, tmp_path, fingerprint="fp")
  steps_per_epoch, n = ppo.epoch_plan(cfg)
  assert n > 1 and result.num_steps == steps_per_epoch  # the first checkpoint
  assert checkpoint.list_steps(tmp_path / "checkpoints") == [steps_per_epoch]
  meta = json.loads((tmp_path / "policy" / "policy.json").read_text())
  assert meta["stopped_at_time_budget"] is True
  assert meta["num_steps"] == steps_per_epoch
  assert meta["planned_steps"] == n * steps_per_epoch
  # the stopping epoch is logged too (Brax logs it after handing over params)
  last = json.loads((tmp_path / "metrics.jsonl").read_text().splitlines()[-1])
  assert last["step"] == steps_per_epoch
  # Resumed with the budget already spent: nothing is trained, the same policy.
  again = ppo.train(env, cfg, tmp_path, fingerprint="fp")
  assert again.num_steps == steps_per_epoch
  for a, b in zip(jax.tree_util.tree_leaves(result.params),
                  jax.tree_util.tree_leaves(again.params)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


_TWO_DEVICE_RUN = """
import json, pathlib, sys
sys.path.insert(0, {tests!r})
import jax
from train_standin import StandInGraspEnv
from second_grasp_jax.train import config, ppo
out = pathlib.Path({out!r})
overrides = {overrides!r}
try:
  ppo.train(StandInGraspEnv(), config.load("cpu-smoke", overrides + ["ppo.num_envs=1"]),
            out / "odd", fingerprint="fp")
  odd_error = None
except ValueError as e:
  odd_error = str(e)
result = ppo.train(StandInGraspEnv(), config.load("cpu-smoke", overrides), out / "run",
                   fingerprint="fp")
print(json.dumps({{"devices": jax.local_device_count(), "num_steps": result.num_steps,
                  "odd_error": odd_error}}))
"""


def test_two_devices_train_export_and_log_each_step_once(tmp_path):
  """Brax pmaps over every local device (2 forced CPU devices here). Its episode
  logger is called once per device, concurrently; without compat's lock each log
  came twice at one step, the second with a bogus steps/s."""
  import json
  import subprocess
  code = _TWO_DEVICE_RUN.format(tests=os.path.dirname(__file__), out=str(tmp_path),
                                overrides=OVERRIDES)
  env = dict(os.environ, JAX_PLATFORMS="cpu",
             XLA_FLAGS="--xla_force_host_platform_device_count=2")
  res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=env, timeout=600)
  assert res.returncode == 0, res.stderr[-3000:]
  summary = json.loads(res.stdout.strip().splitlines()[-1])
  assert summary["devices"] == 2
  assert "ppo.num_envs=1 must be divisible by the 2 local devices" in summary["odd_error"]
  cfg = config.load("cpu-smoke", OVERRIDES)
  assert summary["num_steps"] == cfg.ppo.num_timesteps
  rows = [json.loads(line) for line in
          (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
  episode_steps = [r["step"] for r in rows if "episode/sps" in r]
  assert len(episode_steps) >= 3
  assert episode_steps == sorted(set(episode_steps))  # each step logged once
  assert episode_steps[-1] == cfg.ppo.num_timesteps
  meta = json.loads((tmp_path / "run" / "policy" / "policy.json").read_text())
  assert meta["num_devices"] == 2
  act = policy_lib.load_policy(tmp_path / "run" / "policy")
  obs = np.zeros(meta["obs_size"], np.float32)
  assert np.all(np.isfinite(np.asarray(act(obs))))


_KILLABLE_RUN = """
import json, pathlib, sys, time
sys.path.insert(0, {tests!r})
from train_standin import StandInGraspEnv
from second_grasp_jax.train import config, ppo
cfg = config.load("cpu-smoke", {overrides!r})
# A pause after each checkpoint gives the parent time to SIGKILL mid-run.
result = ppo.train(StandInGraspEnv(), cfg, pathlib.Path({out!r}), fingerprint="fp",
                   on_checkpoint=lambda step: time.sleep({pause}))
print(json.dumps({{"num_steps": result.num_steps}}))
"""


def test_sigkill_mid_run_resumes_from_the_newest_checkpoint(tmp_path):
  """A real SIGKILL (not an exception) between checkpoints: the rerun resumes
  from the newest complete checkpoint and finishes the planned steps."""
  import json
  import re
  import signal
  import subprocess
  import time
  overrides = [o for o in OVERRIDES if not o.startswith(("ppo.num_timesteps",
                                                          "train.num_checkpoints"))]
  overrides += ["ppo.num_timesteps=3072", "train.num_checkpoints=6"]
  cfg = config.load("cpu-smoke", overrides)
  steps_per_epoch, n_epochs = ppo.epoch_plan(cfg)

  def script(pause):
    return _KILLABLE_RUN.format(tests=os.path.dirname(__file__), out=str(tmp_path),
                                overrides=overrides, pause=pause)

  env = dict(os.environ, JAX_PLATFORMS="cpu")
  child = subprocess.Popen([sys.executable, "-c", script(0.5)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
  deadline = time.time() + 300
  while len(checkpoint.list_steps(tmp_path / "checkpoints")) < 2:
    assert child.poll() is None, child.communicate()[1][-3000:]
    assert time.time() < deadline, "no second checkpoint within 300 s"
    time.sleep(0.05)
  child.send_signal(signal.SIGKILL)
  child.communicate()
  assert child.returncode == -signal.SIGKILL
  at_kill = checkpoint.list_steps(tmp_path / "checkpoints")[-1]
  assert steps_per_epoch * 2 <= at_kill < steps_per_epoch * n_epochs

  res = subprocess.run([sys.executable, "-c", script(0.0)], env=env,
                       capture_output=True, text=True, timeout=600)
  assert res.returncode == 0, res.stderr[-3000:]
  resumed = re.search(r"resuming from step_\d+\.npz \(step (\d+)\)", res.stdout)
  assert resumed and int(resumed.group(1)) == at_kill
  assert json.loads(res.stdout.strip().splitlines()[-1])["num_steps"] == cfg.ppo.num_timesteps
  steps = [json.loads(line)["step"] for line in
           (tmp_path / "metrics.jsonl").read_text().splitlines()]
  assert steps == sorted(steps) and steps[-1] == cfg.ppo.num_timesteps
