# PBT: PDO without the auxiliary phase (the paper's ablation): parallel learners, periodic exploitation.
method: pbt
diversity: {enabled: false}
exploitation: {enabled: true}
