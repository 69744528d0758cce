"""``python -m vdtf``: the command line (see :mod:`vdtf.cli`)."""

from .cli import main

raise SystemExit(main())
