"""Payload estimators: the Delta-MMAE banks and the comparators, behind one interface."""
