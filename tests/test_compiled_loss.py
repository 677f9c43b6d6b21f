"""``learner.ppo.compile``: the compiled minibatch loss and its gradients agree with eager mode,
and a compile that fails falls back to eager without losing the step."""

from __future__ import annotations

import logging

import pytest
import torch

from pdo.config import RunConfig
from pdo.learner.compiled import CompiledOrEager
from pdo.learner.ppo import PPOLearner


def _config(compile_loss: bool, **ppo) -> RunConfig:
    return RunConfig(run_id="compiled", env={"id": "Pendulum-v1", "num_envs": 2},
                     learner={"ppo": {"num_steps": 32, "minibatch_size": 16, "update_epochs": 1,
                                      "ent_coef": 0.01, "compile": compile_loss, **ppo}})


def _loss_and_grads(learner: PPOLearner, batch: dict, diagnose: bool):
    learner.optimizer.zero_grad(set_to_none=True)
    loss, diagnostics = learner._minibatch_loss(batch, diagnose=diagnose)
    loss.backward()
    grads = [p.grad.clone() for p in learner._parameters]
    return loss.detach(), diagnostics, grads


@pytest.mark.slow
@pytest.mark.long
def test_the_compiled_loss_and_its_gradients_match_eager_mode():
    torch.set_num_threads(1)
    eager, compiled = PPOLearner(_config(False), seed=3), PPOLearner(_config(True), seed=3)
    assert compiled._minibatch_loss.compiled is not None
    rollout = eager.collect_rollout()
    batch = {key: value[:16] for key, value in rollout.flat().items()}
    for diagnose in (False, True):
        loss_e, diag_e, grads_e = _loss_and_grads(eager, batch, diagnose)
        loss_c, diag_c, grads_c = _loss_and_grads(compiled, batch, diagnose)
        assert compiled._minibatch_loss.compiled is not None, "fell back to eager: nothing was compared"
        torch.testing.assert_close(loss_c, loss_e, rtol=1e-5, atol=1e-6)
        for g_c, g_e in zip(grads_c, grads_e, strict=True):
            torch.testing.assert_close(g_c, g_e, rtol=1e-4, atol=1e-6)
        if diagnose:
            torch.testing.assert_close(diag_c, diag_e, rtol=1e-4, atol=1e-6)
    # a whole update (the last minibatch of each epoch diagnoses) stays with eager's to rounding
    stats_e, stats_c = eager.update(rollout), compiled.update(rollout)
    for (name, value_e), value_c in zip(stats_e.items(), stats_c.values(), strict=True):
        assert value_c == pytest.approx(value_e, rel=1e-3, abs=1e-5), name
    for p_c, p_e in zip(compiled._parameters, eager._parameters, strict=True):
        torch.testing.assert_close(p_c, p_e, rtol=1e-4, atol=1e-5)


def test_a_failing_compile_falls_back_to_eager_once_and_keeps_the_result(caplog):
    calls = []

    def function(x):
        calls.append(x)
        return 2 * x

    wrapped = CompiledOrEager(function, enabled=False)
    assert wrapped.compiled is None and wrapped(3) == 6

    def broken(*args, **kwargs):
        raise RuntimeError("no C++ compiler\nmore lines")

    wrapped.compiled = broken
    with caplog.at_level(logging.WARNING, logger="pdo.learner.compiled"):
        assert wrapped(4) == 8
        assert wrapped(5) == 10
    assert wrapped.compiled is None
    warnings = [r for r in caplog.records if "torch.compile failed" in r.getMessage()]
    assert len(warnings) == 1 and "RuntimeError: no C++ compiler" in warnings[0].getMessage()


def test_an_error_of_the_function_itself_still_surfaces():
    def function(x):
        raise ValueError(f"bad input {x}")

    wrapped = CompiledOrEager(function, enabled=False)
    wrapped.compiled = function  # the compiled path fails the same way, then eager raises it
    with pytest.raises(ValueError, match="bad input 1"):
        wrapped(1)


def test_the_compiled_loss_reads_the_raw_log_std_with_no_clamp_on_it():
    """max_log_std is a projection after the optimiser step (pdo/agent/nets.py), so the graph torch.compile
    captures of the minibatch loss uses the log-std parameter as it is: no clamp (which would zero
    its gradient at the bound) among the parameter's direct users. Captured with a backend that only
    records the graph, so it needs no C++ compiler."""
    torch.set_num_threads(1)
    learner = PPOLearner(_config(False, max_log_std=0.0), seed=3)
    batch = {key: value[:16] for key, value in learner.collect_rollout().flat().items()}
    graphs = []

    def record(graph_module, example_inputs):
        graphs.append(graph_module.graph)
        return graph_module.forward

    torch._dynamo.reset()
    try:
        loss, _ = torch.compile(learner._ppo_loss, backend=record, dynamic=False)(batch, diagnose=True)
    finally:
        torch._dynamo.reset()
    eager, _ = learner._ppo_loss(batch, diagnose=True)
    torch.testing.assert_close(loss, eager)
    inputs = [node for graph in graphs for node in graph.nodes if node.op == "placeholder" and "log_std" in node.name]
    assert len(inputs) == 1, [node.name for graph in graphs for node in graph.nodes]
    users = {str(getattr(user.target, "__name__", user.target)) for user in inputs[0].users}
    assert users and not any(name in users for name in ("clamp", "clamp_max", "clip", "minimum")), users
    learner.close()
