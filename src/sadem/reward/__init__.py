"""sadem.reward."""
