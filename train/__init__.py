"""Stage 6: Brax PPO teacher training, the whole pipeline, evaluation.

Modules: `config` (presets), `ppo` (training, checkpoints, resume), `export` /
`policy` (exported policy and its training-free loader), `metrics` (GSR, mSAD,
ISR, SD with confidence intervals), `evaluate` (`make eval`), `pipeline`
(objects -> renders -> contact -> IK -> train -> eval, cached), `ablate`,
`report`. Importing `second_grasp_jax.train.ppo` installs the JAX compat shim
Brax needs.
"""
