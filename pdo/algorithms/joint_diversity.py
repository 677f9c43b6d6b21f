"""DvD's joint diversity term, split so that no weights travel (issue 11's distributed design).

The term ``-lambda * det(beta K + (1 - beta) I)`` depends on learner i's parameters only through
its actor's outputs on the shared states: means and stds (Gaussian) or probabilities
(categorical), ``(S, A)`` each. So one process gathers the M outputs, computes the gradient of
the term with respect to each learner's outputs (:func:`joint_output_gradients`), and sends
learner i its slice; learner i pushes it back through its own actor with
``torch.autograd.backward(outputs_i, grads_i)`` and adds the result to its PPO gradient. By the
chain rule that equals autograd of the whole joint objective in one process
(``tests/test_joint_diversity.py`` checks it for M = 2, 3, 5, W2 and JSD).

Pure torch: no processes, no transport.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from pdo.algorithms.diversity import mean_pairwise_distance, population_kernel, surrogate_logdet

OUTPUT_NAMES = {"w2": ("means", "stds"), "jsd": ("probs",)}


@dataclass(frozen=True)
class JointGradients:
    det: float  # det(beta K + (1 - beta) I) of the population on these states
    grads: list[dict[str, torch.Tensor]]  # per learner: d(-weight * det) / d(each output the kernel uses)
    logdet: float = float("nan")
    action_distance: float = float("nan")  # mean pairwise distance of the means (W2) or probs (JSD)
    grad_norm: float = float("nan")  # of ``grads``, all learners and outputs together


def joint_output_gradients(kind: str, outputs: list[dict[str, torch.Tensor]], beta: float, weight: float, *,
                           include_std: bool = False, normalization: str = "per_state") -> JointGradients:
    """``outputs[i]``: learner i's actor outputs on the shared states (``means``/``stds`` for W2,
    ``probs`` for JSD), detached. Returns the determinant and each learner's output gradient."""
    names = OUTPUT_NAMES.get(kind)
    if names is None:
        raise ValueError(f"unknown kernel {kind!r}; expected one of {', '.join(OUTPUT_NAMES)}")
    if len(outputs) < 2:
        raise ValueError("the joint term needs at least two learners")
    leaves = []
    for index, output in enumerate(outputs):
        if set(output) != set(names):
            raise ValueError(f"learner {index}: expected outputs {names}, got {sorted(output)}")
        leaves.append({name: output[name].detach().clone().requires_grad_(True) for name in names})
    shapes = {tuple(leaf[name].shape) for leaf in leaves for name in names}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise ValueError(f"every output must be one (states, actions) shape; got {sorted(shapes)}")
    stacked = {name: torch.stack([leaf[name] for leaf in leaves]) for name in names}
    kernel = population_kernel(kind, include_std=include_std, normalization=normalization, **stacked)
    logdet = surrogate_logdet(kernel, beta)
    det = torch.exp(logdet)  # surrogate_det, with the log kept (a det near 0 still logs its log)
    (-weight * det).backward()
    # an output the kernel does not use (the stds without include_std) gets no gradient and is not sent
    grads = [{name: leaf[name].grad for name in names if leaf[name].grad is not None} for leaf in leaves]
    distance = mean_pairwise_distance(stacked[names[0]].detach())
    norm = math.sqrt(sum(float(g.square().sum()) for grad in grads for g in grad.values()))
    return JointGradients(det=float(det.detach()), grads=grads, logdet=float(logdet.detach()),
                          action_distance=float(distance), grad_norm=norm)


def apply_output_gradient(outputs: dict[str, torch.Tensor], grads: dict[str, torch.Tensor]) -> None:
    """Learner side: push the received output gradients back through the actor (accumulates ``.grad``)."""
    unknown = sorted(set(grads) - set(outputs))
    if unknown or not grads:
        raise ValueError(f"gradients for {sorted(grads)} do not match outputs {sorted(outputs)}")
    for name, grad in grads.items():
        if tuple(grad.shape) != tuple(outputs[name].shape):
            raise ValueError(f"{name}: gradient {tuple(grad.shape)} for an output {tuple(outputs[name].shape)}")
    names = sorted(grads)
    torch.autograd.backward([outputs[n] for n in names], [grads[n] for n in names])
