"""The numpy API: names, shapes, and clear errors on bad input."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.casadi_api import casadi_model
from mmbc_casadi.errors import ValidationError

Q = np.radians([0.0, -135.0, 135.0])


def test_api_shapes(model):
    z = np.zeros(3)
    assert model.mass_matrix(Q, 2.3).shape == (3, 3)
    for v in (model.coriolis(Q, z, 1.0), model.gravity(Q, 1.0), model.friction(z),
              model.inverse_dynamics(Q, z, z, 1.0), model.forward_dynamics(Q, z, z, 1.0)):
        assert v.shape == (3,)
    assert model.perturbation_jacobian(Q, z, z, 1.0).shape == (6, 6)
    assert model.noise_input(Q, 1.0).shape == (6, 3)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda m: m.mass_matrix(np.zeros(2)), "q"),
        (lambda m: m.mass_matrix(np.zeros((3, 1))), "q"),
        (lambda m: m.mass_matrix([0.0, np.nan, 0.0]), "q"),
        (lambda m: m.coriolis(Q, [0.0, np.inf, 0.0]), "qdot"),
        (lambda m: m.gravity(Q, -1.0), "payload"),
        (lambda m: m.gravity(Q, np.nan), "payload"),
        (lambda m: m.gravity(Q, 1e3), "payload"),
        (lambda m: m.gravity(Q, "heavy"), "payload"),
        (lambda m: m.inverse_dynamics(Q, Q, "abc"), "qddot"),
        (lambda m: m.forward_dynamics(Q, Q, [1.0, 2.0]), "tau"),
        (lambda m: m.plant_step(Q, Q, Q, 1.0, -0.1), "dt"),
    ],
)
def test_bad_input_names_the_argument(model, call, field):
    with pytest.raises(ValidationError) as err:
        call(model)
    assert err.value.field == field
    assert str(err.value).startswith(f"{field}:")


def test_unknown_model_name():
    with pytest.raises(ValidationError, match=r"unknown model 'puma600'.*puma560"):
        mmbc_casadi.load_model("puma600")


def test_unknown_backend():
    with pytest.raises(mmbc_casadi.errors.ValidationError, match=r"^backend: got 'gpu'; allowed: auto, compiled, vm"):
        mmbc_casadi.load_model(backend="gpu")


@pytest.mark.parametrize("name", [None, 3, ["puma560"]])
def test_load_model_of_a_non_name_is_a_validation_error(name):
    with pytest.raises(mmbc_casadi.errors.ValidationError, match=r"^name: expected a model name or a parameter file"):
        mmbc_casadi.load_model(name)


@pytest.mark.parametrize(("kernel", "args", "message"), [
    ("nope", {"q": [0, 0, 0]}, "kernel: unknown 'nope'"),
    ("mass_matrx", {"q": [0, 0, 0]}, "kernel: unknown 'mass_matrx' (did you mean 'mass_matrix'?)"),
    ("mass_matrix", {"q": [0, 0, 0]}, "payload: missing: mass_matrix takes q, payload"),
    ("mass_matrix", {"q": [0, 0, 0], "payload": 1.0, "qdot": [0, 0, 0]}, "qdot: mass_matrix takes no such argument"),
])
def test_along_names_the_bad_kernel_or_argument(model, kernel, args, message):
    with pytest.raises(mmbc_casadi.errors.ValidationError) as err:
        model.along(kernel, **args)
    assert str(err.value).startswith(message), str(err.value)


@pytest.mark.parametrize("dt", [1e6, 0.0, -1.0, math.inf])
def test_plant_step_refuses_steps_it_cannot_integrate(model, dt):
    with pytest.raises(mmbc_casadi.errors.ValidationError, match=r"^dt: must be"):
        model.plant_step([0, -1.5, 1.5], [0, 0, 0], [0, 0, 0], 1.0, dt)


def test_a_step_that_does_not_stay_finite_is_an_error_not_nan(model):
    """The longest step allowed, with torques no arm could take, blows up: an error, never inf or NaN returned."""
    with pytest.raises(mmbc_casadi.errors.SimulationError, match=r"^plant_step: the result is not finite over dt = 1"):
        model.plant_step([0, -1.5, 1.5], [0, 0, 0], [1e9, -1e9, 1e9], 1.0, 1.0)
    q, qd = model.plant_step([0, -1.5, 1.5], [0, 0, 0], [0, 0, 0], 1.0, 1 / 142)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd))


def test_numpy_scalars_are_numbers(model):
    g = model.gravity(Q, 2.3)
    for a in (np.float64(2.3), np.float32(2.3), np.array(2.3), np.int64(2)):
        np.testing.assert_allclose(model.gravity(Q, a), model.gravity(Q, float(a)))
    np.testing.assert_allclose(model.gravity(Q, np.float64(2.3)), g)


def test_parameter_file_numbers_name_the_field(params):
    from mmbc_casadi.arm.params import parse_params

    text = params.source_text
    for old, new, message in [
        ("gravity_m_s2 = ", "gravity_m_s2 = -9.8 #", "gravity_m_s2: must be >= 0, got -9.8"),
        ("max_kg = ", "max_kg = 0 #", "payload.max_kg: must be > 0, got 0"),
        ("link = ", "link = 9 #", "payload.link: must be in [1, 3], got 9"),
        ("\ngear_ratio = ", "\ngear_ratio = 0 #", "joints[0].gear_ratio: must be non-zero"),
        ("\npaper_sign = ", "\npaper_sign = 2 #", "joints[0].paper_sign: must be 1 or -1, got 2"),
        ("\ncom_m = ", "\ncom_m = [1, 2] #", "joints[0].com_m: expected 3 values, got 2"),
        ("\ncom_m = ", "\ncom_m = [0, 0, nan] #", "joints[0].com_m[2]: must be finite, got nan"),
        ("\nmass_kg = ", "\nmass_kg = 'x' #", "joints[0].mass_kg: expected a number, got str 'x'"),
    ]:
        assert old in text, old
        with pytest.raises(ValidationError) as err:
            parse_params(text.replace(old, new, 1))
        assert str(err.value) == message


@pytest.mark.parametrize(("payload", "text"), [
    (-1.0, "payload: must be in [0, 10] kg, got -1"),
    (np.nan, "payload: must be finite, got nan"),
    (True, "payload: expected a number, got bool True"),
    ("2.5", "payload: expected a number, got str '2.5'"),
    (np.array([2.0]), "payload: expected a number, got ndarray"),
])
def test_scalar_arguments_are_real_numbers(model, payload, text):
    with pytest.raises(ValidationError) as err:
        model.gravity(Q, payload)
    assert str(err.value).startswith(text) and "\n" not in str(err.value)


TIPS = {"panda_link6": 6, "panda_link8": 7, "panda_hand": 7}  # the hand behind two fixed joints: 0.73 kg more


def _gravity_at_tips(urdf, tips) -> dict[str, list[float]]:
    """Each tip's model's gravity at q = 0.3 rad everywhere (VM kernels, read from or written to the kernel cache)."""
    out = {}
    for tip in tips:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no sidecar: the encoder default, the fingers below the hand
            model = mmbc_casadi.load_model(urdf, "vm", tip=tip)
        out[tip] = model.gravity(np.full(model.params.dof, 0.3)).tolist()
    return out


def test_one_urdf_at_three_tips_has_three_sets_of_kernels(tmp_path, monkeypatch):
    """In one process and in a fresh one reading the kernel cache the first one wrote (in another order), each tip's
    model has its own kernels: gravity of its shape, equal to the symbolic model's (``casadi_model``)."""
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path / "cache"))
    urdf = tmp_path / "panda.urdf"
    shutil.copy(resources.files("mmbc_casadi.arm.data").joinpath("panda.urdf"), urdf)  # no sidecar beside it
    want = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for tip, dof in TIPS.items():
            want[tip] = np.array(casadi_model(urdf, tip=tip).gravity(np.full(dof, 0.3), 0.0)).ravel()
    here = _gravity_at_tips(urdf, ["panda_link8", "panda_link6", "panda_hand"])
    code = (f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from test_model import "
            f"_gravity_at_tips; print(json.dumps(_gravity_at_tips({str(urdf)!r}, {list(reversed(TIPS))!r})))")
    fresh = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                                      timeout=300).stdout)
    for got in (here, fresh):
        for tip, dof in TIPS.items():
            assert len(got[tip]) == dof, tip
            np.testing.assert_allclose(got[tip], want[tip], rtol=1e-12, atol=1e-12, err_msg=tip)
    assert abs(want["panda_hand"][1] - want["panda_link8"][1]) > 1.0  # the hand's weight on joint 2, N m


@pytest.mark.parametrize(("call", "needle"), [
    (lambda: mmbc_casadi.load_model("a" * 5000 + ".toml"), r"^name: a path of 5005 characters .* is too long"),
    (lambda: mmbc_casadi.load_model("puma560", tip=5), r"^tip: expected a string or None, got int 5"),
    (lambda: mmbc_casadi.load_model(5), r"^name: expected a model name or a parameter file path, got int 5"),
])
def test_load_model_refuses_bad_arguments_with_validation_errors(call, needle):
    with pytest.raises(ValidationError, match=needle):
        call()


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"seconds": -1}, r"^seconds: must be in \(0, 3600\] s, got -1"),
    ({"seconds": math.inf}, r"^seconds: must be finite, got inf"),
    ({"seconds": 1e300}, r"^seconds: must be in \(0, 3600\] s"),
    ({"dt": 0.0}, r"^dt: must be in \(0, 1\] s, got 0"),
    ({"dt": math.nan}, r"^dt: must be finite, got nan"),
    ({"seconds": 3600.0, "dt": 1e-6}, r"^dt: 3600 s in steps of 1e-06 s is more than 1000000 steps"),
])
def test_energy_drift_refuses_bad_lengths(model, kwargs, needle):
    with pytest.raises(ValidationError, match=needle):
        model.energy_drift(np.zeros(3), np.zeros(3), 0.0, **kwargs)


@pytest.mark.parametrize("flag", ["no", None, 0, 1.0])
def test_friction_must_be_a_bool(model, flag):
    """friction="no" used to mean friction on, None off."""
    with pytest.raises(ValidationError, match=r"^friction: expected true or false"):
        model.inverse_dynamics(np.zeros(3), np.zeros(3), np.zeros(3), 0.0, friction=flag)
    with pytest.raises(ValidationError, match=r"^friction: expected true or false"):
        model.along("inverse_dynamics", q=np.zeros(3), qdot=np.zeros(3), qddot=np.zeros(3), payload=0.0,
                    friction=flag)
    assert np.all(model.friction(np.ones(3), friction=np.bool_(False)) == 0.0)


def test_a_value_just_past_a_bound_is_not_shown_as_the_bound():
    from mmbc_casadi.validate import number

    with pytest.raises(ValidationError, match=r"must be in \[0, 10\] kg, got 10\.000001$"):
        number("payload.mass_kg", 10.000001, 0.0, 10.0, unit="kg")
    with pytest.raises(ValidationError, match=r"must be in \[0, 10\] kg, got -1$"):
        number("payload.mass_kg", -1, 0.0, 10.0, unit="kg")


def test_two_threads_on_one_arm_each_with_its_own_model(model):
    """Each Model owns its kernel buffers (a workspace, as Pinocchio's Data): two threads, each with a copy of one
    arm's Model, compute gravity and mass matrices at different states at once and get the single-threaded values."""
    import sys
    import threading

    rng = np.random.default_rng(5)
    states = [rng.uniform(-1.5, 1.5, (200, 3)) for _ in range(2)]
    expected = [[(model.gravity(q, 1.0), model.mass_matrix(q, 1.0)) for q in qs] for qs in states]
    got: list[list] = [[], []]

    def work(i: int) -> None:
        mine = model.copy()
        for _ in range(5):
            got[i] = [(mine.gravity(q, 1.0), mine.mass_matrix(q, 1.0)) for q in states[i]]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as possible: shared buffers would be overwritten mid-call
    try:
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(interval)
    for i in range(2):
        for (g, m), (g0, m0) in zip(got[i], expected[i]):
            np.testing.assert_array_equal(g, g0)
            np.testing.assert_array_equal(m, m0)
    a, b = model.copy(), model.copy()  # the property the threads rely on: no buffer is shared
    a.gravity(states[0][0], 1.0)
    b.gravity(states[1][0], 1.0)
    qa, qb = a._workspace["gravity"].inp["q"], b._workspace["gravity"].inp["q"]
    assert not np.shares_memory(qa, qb)
    np.testing.assert_array_equal(qa, states[0][0])  # b's call left a's input alone
