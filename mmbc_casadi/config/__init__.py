"""Configuration: scenario and sweep files, and the shipped ones."""
