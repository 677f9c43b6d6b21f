# DSE-UCB: DvD's objective with the paper's similarity kernel, lambda picked by UCB.
method: dse_ucb
diversity: {enabled: false}
bandit: {algorithm: ucb, arms: [0.0, 0.5]}
