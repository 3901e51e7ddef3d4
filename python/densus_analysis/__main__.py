"""`python3 -m densus_analysis ...`: see cli.py."""

from .cli import main

raise SystemExit(main())
