"""Developer and user tools run from a source checkout (``python -m tools.NAME``); not installed."""
