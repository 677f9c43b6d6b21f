"""Dogfight (JSBSim) and MuJoCo task helpers; importing registers ``pdo/Dogfight-v0``.

A task of your own registers itself the same way, in a module named in ``env.packages``
(``pdo.config.user_packages`` imports it in every process)."""

from gymnasium.envs.registration import register, registry

if "pdo/Dogfight-v0" not in registry:
    register(id="pdo/Dogfight-v0", entry_point="pdo.envs.dogfight.env:DogfightEnv")
