"""sadem.evaluate: learning curves, demos, reports and the one-step oracle (`oracle.py`)."""
