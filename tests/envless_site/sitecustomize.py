"""Test-only (tests/test_envless.py puts this folder on PYTHONPATH): registers an env whose
package is not installed, as gymnasium registers its MuJoCo envs on a machine without mujoco."""

import gymnasium

gymnasium.register(id="Missing-v0", entry_point="not_installed_pkg.envs:Env")
