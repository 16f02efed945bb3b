"""The kernels: their declaration (no CasADi), their CasADi expressions, and the C generator.

Everything in this folder and in ``arm/`` decides the generated code (see :mod:`.fingerprint`).
"""
