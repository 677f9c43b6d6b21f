# PDO: reward phase in M learners, diversity phase in one diversifier, archive entry on merit only.
method: pdo
diversity: {enabled: true}  # selection: clustered on a grid archive, top on a priority one
exploitation: {enabled: true, selection: uniform}
