"""cablecam.analysis: everything done on models and results outside the loop, and the CLI."""
