"""Experiments: a spec's matrix of methods x seeds x tasks (spec.py), run on this host (runner.py)
or as Slurm jobs (slurm.py), each run a `pdo run` process of its own."""
