"""`python -m sweeps.paper`: rewrite, --check or --figures (see sweeps.paper)."""

from sweeps.paper import main

raise SystemExit(main())
