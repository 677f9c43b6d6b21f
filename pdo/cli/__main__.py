"""``python -m pdo.cli``: the ``pdo`` command."""

from .app import main

raise SystemExit(main())
