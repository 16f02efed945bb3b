"""The physical pieces of the loop: trajectory, plant, eq.-18 controller."""
