"""The closed loop: ``simulate``, its two engines (Python and fused) and its results."""
