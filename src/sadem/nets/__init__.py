"""sadem.nets."""
