"""``python -m aic_cl`` is ``aic-render``."""

from .cli import render_main

raise SystemExit(render_main())
