"""Your own task: import ``env.packages`` and check that the env and the descriptor they name exist.

As rl-zoo's ``--gym-packages``: every process that builds an env (the coordinator, each worker,
a ``pdo worker`` on another host) imports the modules of ``env.packages`` first, so that their
``gymnasium.register`` and ``register_descriptor`` calls have run. :func:`check_task` runs in
``pdo.run`` before anything is started, so a run that names a missing module, an unregistered env
or an unknown descriptor is refused with the name that failed. The config's own validators only
check the forms: importing user code is a side effect, and it happens here.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from gymnasium import error as gym_error
from gymnasium.envs import registration

import pdo.envs  # noqa: F401  (registers the dogfight, so that its id counts as registered)
from pdo.config import EnvConfig
from pdo.envs.descriptors import get_descriptor


class TaskError(ValueError):
    """The task a config names cannot be built here (a ValueError: ``pdo run`` reports it as a config error)."""


def load_user_packages(env: EnvConfig) -> list[ModuleType]:
    """Import every module of ``env.packages`` (once per process: Python caches imports)."""
    modules = []
    for name in env.packages:
        try:
            modules.append(importlib.import_module(name))
        except Exception as exc:  # any failure of the user's import (a missing dependency, a bug) refuses the run
            raise TaskError(f"env.packages: cannot import {name!r}: {exc}") from exc
    return modules


def check_task(env: EnvConfig) -> None:
    """Import ``env.packages``, then check that ``env.id`` is registered and ``env.descriptor`` resolves."""
    load_user_packages(env)
    # what gymnasium.make looks up: ``module:Env-v0`` ids and unversioned names included
    find_spec = getattr(registration, "_find_spec", registration.spec)
    try:
        find_spec(env.id)
    except (gym_error.Error, ImportError) as exc:
        where = f"after importing env.packages {env.packages}" if env.packages else "env.packages is empty"
        raise TaskError(f"env.id {env.id!r} is not registered ({where}): {exc}") from exc
    if env.descriptor is not None:
        try:
            get_descriptor(env.descriptor)
        except ValueError as exc:
            raise TaskError(f"env.descriptor: {exc}") from exc
