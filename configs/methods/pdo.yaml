# PDO: reward phase in M learners, diversity phase in one diversifier, archive entry on merit only.
method: pdo
# the authors' phase (pdo/server.py with pdo/dse.py): det(beta K + (1 - beta) I) under the per-state
# normaliser. The other named option, pooled with log det, is the ablation's "-pooled-logdet" arm
# (docs/implementation_details.md, "Variance normalisation" and "Objective").
diversity: {enabled: true, normalization: per_state, objective: det}  # selection: clustered on a grid archive, top on a priority one
exploitation: {enabled: true, selection: uniform}
