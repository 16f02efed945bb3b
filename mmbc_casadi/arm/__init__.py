"""The arm: parameter files and the symbolic equations of motion (CasADi SX)."""
