"""The `pdo` command and its `pdo-*` aliases (app.py), each subcommand's body where it is not a
role's (worker, router, evaluate, demo), and the config arguments they share (args.py)."""
