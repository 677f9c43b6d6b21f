# DvD (Parker-Holder et al. 2020): J = (1 - lambda) sum J_pi + lambda det(K), lambda by Thompson sampling.
method: dvd
# the authors' DSE (dse/server.py with pdo/dse.py): the kernel's variance normaliser per state across
# the M policies, no std term (their alpha=None; the paper: "without the Frobenius norm of the covariance
# matrix, because we use deterministic evaluation"). The joint term is always det. Pooled normalisation
# makes its gradient ~1e-5 of PPO's (docs/methods/dvd.md, "Gradient ratio").
diversity: {enabled: false, normalization: per_state, include_std: false}
bandit: {algorithm: thompson, arms: [0.0, 0.5]}
