"""sadem.evaluate: learning curves, demos and reports."""
