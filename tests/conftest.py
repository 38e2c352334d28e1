"""Shared fixtures. JAX compile time dominates the suite: compiled functions and
built models are shared through session-scoped fixtures, and sizes stay small."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# Persistent compilation cache: repeated runs of the suite reuse XLA executables.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                      os.path.join(os.path.dirname(__file__), "..", ".jax_cache"))
