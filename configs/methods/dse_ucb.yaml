# DSE-UCB: DvD's objective with the paper's similarity kernel, lambda picked by UCB.
method: dse_ucb
# the authors' DSE normaliser and distance, as in dvd.yaml (docs/methods/dvd.md, "Gradient ratio")
diversity: {enabled: false, normalization: per_state, include_std: false}
bandit: {algorithm: ucb, arms: [0.0, 0.5]}
