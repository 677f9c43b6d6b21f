"""Moved to ``pdo.experiments.runner``. Kept so that ``python -m pdo.coordinator.experiment``, which older reports and
scripts name, still runs; nothing imports it (the coordinator sits below the CLI)."""

if __name__ == "__main__":
    import runpy

    runpy.run_module("pdo.experiments.runner", run_name="__main__", alter_sys=True)
