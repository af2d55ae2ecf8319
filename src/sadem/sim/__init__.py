"""sadem.sim."""
