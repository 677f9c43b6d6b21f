# DvD (Parker-Holder et al. 2020): J = (1 - lambda) sum J_pi + lambda det(K), lambda by Thompson sampling.
method: dvd
diversity: {enabled: false}
bandit: {algorithm: thompson, arms: [0.0, 0.5]}
