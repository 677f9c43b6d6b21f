"""A task package whose import fails (its simulator is missing), for the refusal test."""

raise ImportError("pdo_demo_broken needs the reach simulator, which is not installed")
