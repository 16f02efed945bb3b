"""``mmbc export-c``: the configuration header of the C controller (``codegen/mmbc_controller.h``).

The header holds the sizes (joints, hypotheses, windows, the kernels' work buffers) and the
constants of one :class:`~mmbc_casadi.loop.controller.Controller`: its gains, the arm's torque
limits, the bank and the filters' constants and the bank's state at t0, built by the same functions
the fused engine uses (:func:`~mmbc_casadi.loop.fused.mmbc_constants`, :func:`~.fused.mmbc_start`),
so the C controller, the fused engine and the Python Controller run one configuration.
"""

from __future__ import annotations

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.estimators.base import fused_family
from mmbc_casadi.kernels.declaration import WINDOWS
from mmbc_casadi.loop import fused
from mmbc_casadi.loop.controller import Controller

C_KERNELS = ("control_law", "desired_terms", "actuate")
"""The kernels the C controller calls besides ``mmbc_step_k<K>``."""


def c_initializer(values: np.ndarray, digits: int | None = None) -> str:
    """A C initializer of every value, column-major: to full precision, or to ``digits`` significant digits with
    round-off below ``10**-digits`` of the largest value written as 0 (for constants computed by LAPACK or ``exp``,
    whose last bits can differ between machines: a committed header the same wherever it is generated)."""
    flat = np.ravel(np.asarray(values, dtype=float), order="F")
    if digits is None:
        return "{" + ", ".join(repr(float(v)) for v in flat) + "}"
    tiny = 10.0**-digits * float(np.max(np.abs(flat), initial=0.0))
    return "{" + ", ".join(f"{0.0 if abs(v) < tiny else float(v):.{digits}g}" for v in flat) + "}"


def config_header(ctrl: Controller, source: str = "", digits: int | None = None) -> str:
    """``mmbc_config.h`` for ``ctrl``.

    Parameters
    ----------
    ctrl : Controller
        An MMBC controller whose estimator the fused step runs (the default configuration, K of
        :data:`~mmbc_casadi.kernels.declaration.FUSED_BANK_SIZES`), on compiled kernels.
    source : str
        What it was made from, for the header's comment.
    digits : int, optional
        Write the computed constants (gains, fit, memories, covariance) to this many significant
        digits, so that a committed header is the same wherever it is generated; default full precision.

    Returns
    -------
    str
        The header's text.

    Raises
    ------
    ValidationError
        An estimator the C controller does not run, a bank size without a fused step, the filters'
        closed-loop model, or kernels without a C library (the VM backend).
    """
    if fused_family(type(ctrl.estimator)) != "mmbc":
        raise ValidationError("estimator", f"the C controller runs MMBC's bank only, not {ctrl.estimator.name!r}")
    reason = fused.unsupported_estimator(ctrl.settings.estimator)
    if reason:
        raise ValidationError("estimator", f"the C controller runs the default estimator configuration only: {reason}")
    model, est = ctrl.model, ctrl.settings.estimator
    k = len(est.bank_kg)
    const = fused.mmbc_constants(model, est, ctrl.gains, ctrl.dt, ctrl.settings.friction)
    if float(const["closed_loop"][0]) != 0.0:
        raise ValidationError("estimator.filter_model", "the C controller linearises the filters about the desired "
                              "motion or the measured state, not the closed-loop model")
    start = fused.mmbc_start(model, est)
    kernels = [model.kernels[name] for name in (*C_KERNELS, f"mmbc_step_k{k}")]
    sizes = np.max([kern.work_sizes for kern in kernels], axis=0)
    def c(values: np.ndarray) -> str:  # a computed constant: rounded when asked
        return c_initializer(values, digits)

    def one(value: np.ndarray | float) -> str:
        return c(np.atleast_1d(value))[1:-1]

    exact = c_initializer  # a given constant: always every digit
    fields = {
        "dt": repr(ctrl.dt), "kp": c(ctrl.gains.kp), "kv": c(ctrl.gains.kv),
        "limit": exact(model.params.array("torque_limit_nm")),
        "friction_scale": repr(float(const["friction_scale"][0])),
        "a0": repr(float(ctrl.settings.controller.initial_estimate_kg)), "bank_kg": exact(const["bank_kg"]),
        "fit": c(const["fit"]), "qw": exact(const["qw"]), "r_var": exact(const["r_var"]),
        "floor_": repr(float(const["floor"][0])), "memory": one(const["memory"]),
        "window_memories": c(const["window_memories"]), "window_gamma": repr(float(const["window_gamma"][0])),
        "forcing": repr(float(const["forcing"][0])), "interpolate": repr(float(const["interpolate"][0])),
        "closed_loop": repr(float(const["closed_loop"][0])), "about_desired": repr(float(const["about_desired"][0])),
        "restart": repr(float(const["restart"][0])), "P0": c(start["P"]), "log_p0": c(start["log_p"]),
        "support0": exact(start["support"]), "windows0": exact(start["windows"]),
        "best0": repr(float(start["best"][0])),
    }
    arm = model.params.name
    lines = [f"/* mmbc_config.h: the C controller's sizes and constants{f' ({source})' if source else ''}: arm {arm},",
             f" * MMBC with K = {k} hypotheses, {ctrl.settings.sample_rate_hz:g} Hz.  Written by mmbc export-c; do not "
             "edit.  See codegen/mmbc_controller.h. */",
             "#ifndef MMBC_CONFIG_H", "#define MMBC_CONFIG_H", f'#include "mmbc_{arm}.h"',
             f"#define MMBC_ARM {arm}", f"#define MMBC_N {model.n}", f"#define MMBC_K {k}",
             f"#define MMBC_W {WINDOWS}", f"#define MMBC_FIT {const['fit'].size}",
             *(f"#define MMBC_SZ_{name} {int(v)}" for name, v in zip(("ARG", "RES", "IW", "W"), sizes)),
             "#define MMBC_CONFIG_INIT { \\",
             *(f"  .{name} = {value}, \\" for name, value in fields.items()), "}", "#endif", ""]
    return "\n".join(lines)


CONTROLLER_SOURCES = ("mmbc_controller.h", "mmbc_controller.c")
"""The C controller's own files (``codegen/``, installed as ``mmbc_casadi._csrc``)."""


def export_files(ctrl: Controller, source: str = "") -> dict[str, bytes]:
    """Everything a C build of ``ctrl`` needs, by file name.

    Build with ``cc -O2 -I. your_loop.c mmbc_controller.c mmbc_<arm>.c -lm`` (see codegen/README.md).

    Parameters
    ----------
    ctrl : Controller
        As for :func:`config_header`.
    source : str
        What it was made from, for the header's comment.

    Returns
    -------
    dict of str to bytes
        ``mmbc_config.h`` (:func:`config_header`, full precision), the C controller's sources and the arm's
        generated kernels (``mmbc_<arm>.c``, ``.h``).
    """
    from mmbc_casadi.files import shipped
    from mmbc_casadi.kernels.fingerprint import c_basename
    from mmbc_casadi.runtime.loader import generated_folder

    files = {"mmbc_config.h": config_header(ctrl, source).encode()}
    csrc = shipped("_csrc", "codegen")
    files.update({name: (csrc / name).read_bytes() for name in CONTROLLER_SOURCES})
    kernels, base = generated_folder(ctrl.model.params), c_basename(ctrl.model.params)
    files.update({f"{base}{ext}": (kernels / f"{base}{ext}").read_bytes() for ext in (".c", ".h")})
    return files
