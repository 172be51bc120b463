"""Figure helpers for the notebooks, one module per subject (``room``, ``detection``, ...)."""
