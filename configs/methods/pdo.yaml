# PDO: reward phase in M learners, diversity phase in one diversifier, archive entry on merit only.
method: pdo
diversity: {enabled: true, selection: top}
exploitation: {enabled: true, selection: uniform}
