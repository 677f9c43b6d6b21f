"""A user's task package, as ``env.packages: [pdo_demo_task]`` names it: importing it registers
the env ``PdoDemo/Reach-v0`` and the descriptor ``demo_final_position``."""

from gymnasium.envs.registration import register, registry

from pdo.envs.descriptors import descriptor_names, register_descriptor

from .descriptors import final_position

ENV_ID = "PdoDemo/Reach-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="pdo_demo_task.env:ReachEnv", max_episode_steps=16)
if "demo_final_position" not in descriptor_names():
    register_descriptor("demo_final_position")(final_position)
