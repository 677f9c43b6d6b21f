# The smoke scale of pdo-pendulum.yaml with one PPG learner (an auxiliary phase every 2 iterations).
extends: ppo-pendulum.yaml
run_id: smoke-ppg
method: ppg
learner: {algo: ppg, ppg: {n_pi: 2, epoch_pi: 2, epoch_vf: 2, epoch_aux: 2, aux_minibatch_size: 32}}
