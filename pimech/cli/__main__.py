"""``python -m pimech.cli``."""

from . import main

raise SystemExit(main())
