"""``python -m nlosloc.cli``."""

from nlosloc.cli import main

raise SystemExit(main())
