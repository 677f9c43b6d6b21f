# EDO-CS (Wang et al. 2022): like DSE-UCB, with clustering-based selection of the agents to train.
method: edo_cs
# the authors' DSE normaliser and distance, as in dvd.yaml (docs/methods/dvd.md, "Gradient ratio")
diversity: {enabled: false, normalization: per_state, include_std: false}
bandit: {algorithm: ucb, arms: [0.0, 0.5]}
exploitation: {enabled: true, selection: clustered}
