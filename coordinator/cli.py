"""Moved to ``pdo.cli.app``. Kept so that ``python -m pdo.coordinator.cli``, which older reports and
scripts name, still runs; nothing imports it (the coordinator sits below the CLI)."""

if __name__ == "__main__":
    import runpy

    runpy.run_module("pdo.cli.app", run_name="__main__", alter_sys=True)
