"""Dogfight (JSBSim) and MuJoCo task helpers; importing registers ``pdo/Dogfight-v0``."""

from gymnasium.envs.registration import register, registry

if "pdo/Dogfight-v0" not in registry:
    register(id="pdo/Dogfight-v0", entry_point="pdo.envs.dogfight.env:DogfightEnv")
