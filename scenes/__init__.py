"""Scenes bundled with aic_cl (only ``cornell-box`` is installed with the package)."""
