"""torch.compile for the minibatch loss, with a fallback to eager where it cannot compile.

On CPU a small network's minibatch step is mostly per-operator overhead (dozens of tiny kernels
forward and backward); inductor fuses them. Compilation needs a C++ compiler and takes tens of
seconds once per process, so it is a config choice (``learner.ppo.compile``), off by default.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import torch

log = logging.getLogger(__name__)


class CompiledOrEager:
    """Calls ``function`` through ``torch.compile``; if compiling or running the compiled code fails,
    warns once and calls the eager ``function`` from then on (an error of the function itself then
    surfaces from the eager call, unchanged)."""

    def __init__(self, function: Callable[..., Any], enabled: bool) -> None:
        self.eager = function
        self.compiled: Callable[..., Any] | None = torch.compile(function, dynamic=False) if enabled else None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self.compiled is not None:
            try:
                return self.compiled(*args, **kwargs)
            except Exception as error:  # a missing compiler, an unsupported op: train on, in eager
                log.warning("torch.compile failed (%s: %s); the loss runs in eager mode from now on",
                            type(error).__name__, str(error).splitlines()[0] if str(error) else "")
                self.compiled = None
        return self.eager(*args, **kwargs)
