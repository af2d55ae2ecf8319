"""sadem.agents."""
