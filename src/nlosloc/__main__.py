"""Run the CLI as ``python -m nlosloc``."""

import sys

from nlosloc.cli import main

sys.exit(main())
