"""What is built on the loop: ``mmbc reproduce`` (studies, figures) and ``mmbc bench``."""

STUDIES = ("fig2", "fig3", "fig4", "trajectories", "estimators", "compare", "future", "generalization", "ur5",
           "via-points", "panda")
"""The studies of ``mmbc reproduce``, in the order ``all`` runs them (here, so the CLI lists them without imports)."""

GENERALIZATION_ARMS = ("puma560", "ur5", "panda")
"""The arms of ``mmbc reproduce generalization --arm`` (here, so the CLI lists them without imports)."""
