# EDO-CS (Wang et al. 2022): like DSE-UCB, with clustering-based selection of the agents to train.
method: edo_cs
diversity: {enabled: false}
bandit: {algorithm: ucb, arms: [0.0, 0.5]}
exploitation: {enabled: true, selection: clustered}
