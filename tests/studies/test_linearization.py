"""The linearisation study (issue 16): every method from the toolkit's model (the shipped kernels, the MX RNE, the
truncated Panda chains), the Pinocchio models of the same arms, the C driver, the fits, and the bench's messages
without Pinocchio.

Pinocchio is optional (``pip install -e '.[bench]'``): the tests that need it are skipped, saying so, when it is
absent.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mmbc_casadi.studies import linearization as lin

PIN = lin.pinocchio()
needs_pin = pytest.mark.skipif(PIN is None, reason="Pinocchio (pin) is not installed: pip install -e '.[bench]'")

RTOL = 1e-9


def rel(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b|."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


@pytest.fixture(scope="module")
def puma_params():
    return lin.load_params("puma560")


@pytest.fixture(scope="module")
def puma(puma_params):
    if PIN is None:
        pytest.skip("Pinocchio (pin) is not installed: pip install -e '.[bench]'")
    return lin.chain_of(lin.ArmSpec("puma560"), puma_params)


def states(params, count=8, seed=3):
    return lin.random_states(params, count, seed)


@needs_pin
@pytest.mark.parametrize("payload", [0.0, 2.3, 7.9])
def test_the_pinocchio_puma_reproduces_the_toolkit(model, puma, puma_params, payload):
    """M, g, c = C(q, qd) qd, the forward dynamics and F' of a pin.Model built from the DH file equal the
    toolkit's to 1e-9, friction off (the PUMA's paper angles mapped by sign and offset)."""
    pm = lin.pin_model(puma, payload)
    data = pm.createData()
    s = puma.sign
    for q, qd, tau in states(puma_params):
        qm, vm, tm = puma.to_model(q, qd, tau)
        m = PIN.crba(pm, data, qm)
        m = np.triu(m) + np.triu(m, 1).T
        assert rel(s[:, None] * m * s[None, :], model.mass_matrix(q, payload)) < RTOL
        g = PIN.computeGeneralizedGravity(pm, data, qm)
        assert rel(s * g, model.gravity(q, payload)) < RTOL
        c = PIN.nonLinearEffects(pm, data, qm, vm) - g
        assert rel(s * c, model.coriolis(q, qd, payload)) < RTOL
        qdd = PIN.aba(pm, data, qm, vm, tm)
        assert rel(s * qdd, model.forward_dynamics(q, qd, tau, payload, friction=False)) < RTOL
        dq, dv, _ = PIN.computeABADerivatives(pm, data, qm, vm, tm)
        fp = puma.jacobian_from_model(np.block([[np.zeros((3, 3)), np.eye(3)], [dq, dv]]))
        assert rel(fp, model.perturbation_jacobian(q, qd, tau, payload, friction=False)) < RTOL


@pytest.mark.parametrize("name", ["puma560", "ur5"])
def test_every_casadi_method_is_the_toolkits_model(name):
    """The F' and forward dynamics the study generates for arms without a shipped library are the shipped kernels'
    exactly; CasADi's AD on build(params, MX), through the solve and through the inverse dynamics, equals them to
    1e-12; with friction on too (friction_scale = 1)."""
    from mmbc_casadi.model import load_model

    params = lin.load_params(name)
    model = load_model(name, backend="compiled")
    sx = lin.symbolic_functions(params, "t_")
    mx, mx_id = lin.mx_ad_function(params, "t_"), lin.mx_ad_function(params, "t_", "id")
    assert (mx.name(), mx_id.name()) == ("t_fp_mx", "t_fp_mxid")
    assert mx.name_in() == list(lin._KERNEL_PORTS) and not mx.is_a("SXFunction")
    for q, qd, tau in states(params, 4):
        for friction in (0.0, 1.0):
            ref = model.perturbation_jacobian(q, qd, tau, 2.3, friction=bool(friction))
            assert rel(np.array(sx["perturbation_jacobian"](q, qd, tau, 2.3, friction)), ref) == 0.0
            assert rel(np.array(mx(q, qd, tau, 2.3, friction)), ref) < 1e-12
            assert rel(np.array(mx_id(q, qd, tau, 2.3, friction)), ref) < 1e-12
        fd = np.array(sx["forward_dynamics"](q, qd, tau, 2.3, 0.0)).ravel()
        assert rel(fd, model.forward_dynamics(q, qd, tau, 2.3, friction=False)) == 0.0


def test_the_panda_cut_at_a_link_is_the_toolkits_chain():
    """truncated_params at the sidecar's tip is load_params("panda"); cut at panda_link<k>, the chain has k joints,
    the sidecar's values for them, and the payload at the link frame's origin."""
    whole = lin.load_params("panda")
    assert lin.truncated_params("panda", "panda_link8").joints == whole.joints
    assert lin.truncated_params("panda", "panda_link8").payload_offset_m == whole.payload_offset_m
    specs = lin.sweep_specs()
    assert specs[-1].tip == "panda_link8" and specs[0].key == "panda to panda_link2" and len(specs) == 6
    for k in (2, 4):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the links below the cut are left out on purpose, without a word
            cut = lin.truncated_params("panda", f"panda_link{k}")
        assert cut.dof == k
        assert [j.name for j in cut.joints] == [j.name for j in whole.joints[:k]]
        assert [j.reflected_inertia for j in cut.joints] == [j.reflected_inertia for j in whole.joints[:k]]
        assert cut.payload_offset_m == (0.0, 0.0, 0.0)
    with pytest.raises(lin.ValidationError, match="not a URDF arm"):
        lin.truncated_params("puma560", "link2")


@needs_pin
@pytest.mark.parametrize("name, tip", [("ur5", None), ("panda", None), ("panda", "panda_link4")])
def test_the_pinocchio_urdf_chains_reproduce_the_toolkit(name, tip):
    """The study's Pinocchio model of each URDF chain (the toolkit's URDF, cut at the tip; its payload and rotor
    inertias) gives the toolkit's F' to 1e-9; for the whole arms also the test suite's own Pinocchio oracle
    (tests/helpers/pinocchio_arms.py) does."""
    spec = lin.ArmSpec(name, tip)
    params = lin.arm_params(spec)
    chain = lin.chain_of(spec, params)
    assert chain.n == params.dof and chain.payload_joint == params.dof - 1
    pm = lin.pin_model(chain, 1.5)
    data = pm.createData()
    fp = lin.symbolic_functions(params, "u_")["perturbation_jacobian"]
    oracle = None
    if tip is None:
        from helpers import pinocchio_arms

        oracle = pinocchio_arms.shipped_arm(name, 1.5, urdf=pinocchio_arms.vendored_urdf(name))
    n = params.dof
    for q, qd, tau in states(params, 4):
        dq, dv, _ = PIN.computeABADerivatives(pm, data, q, qd, tau)
        got = np.array(fp(q, qd, tau, 1.5, 0.0))
        assert rel(got[n:], np.hstack([dq, dv])) < RTOL
        if oracle is not None:
            assert rel(got, oracle.state_jacobian(q, qd, tau)) < RTOL


def test_the_urdf_is_cut_at_the_tip():
    """Links beyond the tip go with their joints; movable joints off the root-to-tip path are locked."""
    text = """<robot name="r">
      <link name="base"/><link name="a"/><link name="b"/><link name="hand"/><link name="finger"/><link name="side"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="a"/></joint>
      <joint name="j2" type="revolute"><parent link="a"/><child link="b"/></joint>
      <joint name="hand_joint" type="fixed"><parent link="b"/><child link="hand"/></joint>
      <joint name="finger_joint" type="prismatic"><parent link="hand"/><child link="finger"/></joint>
      <joint name="side_joint" type="revolute"><parent link="a"/><child link="side"/></joint>
    </robot>"""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(lin.chain_urdf(text, "b"))
    assert {e.get("name") for e in root.findall("link")} == {"base", "a", "b", "side"}
    assert {j.get("name"): j.get("type") for j in root.findall("joint")} == {
        "j1": "revolute", "j2": "revolute", "side_joint": "fixed"}
    with pytest.raises(lin.ValidationError, match="no link 'nope'"):
        lin.chain_urdf(text, "nope")


def test_the_c_driver_differences_and_calls(model, puma_params, tmp_path):
    """The C driver's central differences equal the Python ones on the same kernel; its F' of the toolkit's
    kernel equals the loader's; its timing output has a line per round and method."""
    driver = lin.build_driver(tmp_path)
    st = states(puma_params, 4)
    sfile = lin.states_file(tmp_path / "s.txt", st)
    fd_c = lin.c_dump(driver, sfile, "fd:{}:{}".format(*model.kernels.symbol("forward_dynamics")), 3)
    fp_c = lin.c_dump(driver, sfile, "call:{}:{}".format(*model.kernels.symbol("perturbation_jacobian")), 3)
    k = model.kernels.fresh("forward_dynamics", payload=np.array([lin.PAYLOAD_KG]), friction_scale=np.zeros(1))
    call, fp = lin.fd_python(k, 3)
    for i, (q, qd, tau) in enumerate(st):
        for port, value in zip(("q", "qd", "tau"), (q, qd, tau)):
            k.inp[port][:] = value
        call()
        np.testing.assert_allclose(fd_c[i], fp, rtol=0, atol=1e-12 * np.max(np.abs(fp)))
        exact = model.perturbation_jacobian(q, qd, tau, lin.PAYLOAD_KG, friction=False)
        assert rel(fp_c[i], exact) == 0.0
        assert rel(fp, exact) < 1e-7  # central differences: about eps^(2/3)
    per_round = lin.c_timings(driver, sfile, {"a": "call:{}:{}".format(*model.kernels.symbol("perturbation_jacobian")),
                                              "b": "fill:{}:{}".format(*model.kernels.symbol("sample_mmbc_k3"))},
                              rounds=2, run_s=0.002)
    assert {k: len(v) for k, v in per_round.items()} == {"a": 2, "b": 2}
    assert all(t > 0 for v in per_round.values() for t in v)


def test_growth_fit_crossover_and_verdict():
    """t = c n^b is recovered from exact points; the crossover is where two fits meet; the verdict says whether
    it was measured or extrapolated."""
    cubic = {n: 100.0 * n ** 3 for n in (3, 6, 7)}
    square = {n: 400.0 * n ** 2 for n in (3, 6, 7)}
    a, b = lin.fit_growth(cubic), lin.fit_growth(square)
    assert a["exponent"] == pytest.approx(3.0) and a["coefficient_ns"] == pytest.approx(100.0)
    assert lin.crossover(a, b) == pytest.approx(4.0)
    assert lin.fit_growth({3: 1.0}) is None and lin.crossover(a, None) is None
    ref, other = {"points": cubic, "fit": a}, {"points": square, "fit": b}
    assert lin.verdict(ref, other) == ("faster at n = 6, 7; faster above n = 4.0 (measured, n^2.00 against "
                                       "n^3.00)")
    late = {n: 1000.0 * n ** 2 for n in (3, 6, 7)}
    assert "faster above n = 10.0 (extrapolated" in lin.verdict(ref, {"points": late, "fit": lin.fit_growth(late)})
    assert lin.verdict(other, ref).startswith("faster at n = 3; faster only below n = 4.0")
    assert lin.verdict({"points": {3: 1.0}, "fit": None}, {"points": {3: 2.0}, "fit": None}) == \
        "slower at every n measured (one n: no fit)"


def test_a_sample_by_substitution():
    arm = {"sample": {"c_ns": 7000.0, "py_ns": 8000.0, "symbolic_c_ns": 300.0},
           "methods": {"symbolic-c": {"ns": 300.0}, "pin-cpp": {"ns": 1300.0}, "pin-py": {"ns": 2300.0}}}
    rows = {r["method"]: r for r in lin.sample_share(arm)}
    assert rows["symbolic-c"]["sample_ns"] == 7000.0
    assert rows["pin-cpp"]["sample_ns"] == 8000.0 and rows["pin-py"]["sample_ns"] == 10000.0


def test_without_pinocchio_the_bench_says_so(monkeypatch, tmp_path, model):
    """No Pinocchio: its rows are skipped with the reason; the rest is measured, against the toolkit's kernel."""
    monkeypatch.setattr(lin, "pinocchio", lambda: None)
    driver = lin.build_driver(tmp_path)
    puma = lin.measure_arm(lin.ArmSpec("puma560"), tmp_path, driver, None, rounds=1, run_s=0.001,
                           count_instructions=False, log=lambda s: None, opt="-O0")
    assert puma["skipped"] == {"pinocchio": lin.PIN_MISSING} and "pip install 'mmbc-casadi[bench]'" in lin.PIN_MISSING
    assert set(puma["methods"]) == {"symbolic-c", "symbolic-py", "mx-ad-c", "mx-ad-py", "mx-ad-id-c", "mx-ad-id-py",
                                    "fd-c", "fd-py"}
    for key, m in puma["methods"].items():
        assert m["accuracy"]["max"] < (1e-7 if key.startswith("fd") else 1e-12), key
    assert "| symbolic-c:" in lin.arm_table(puma) and lin.sample_share(puma)


def test_pinocchio_is_an_extra_never_a_dependency():
    """pin and example-robot-data are in the bench extra only; no module imports Pinocchio at import time."""
    import tomllib
    from pathlib import Path

    checkout = Path(__file__).resolve().parents[2]
    project = tomllib.loads((checkout / "pyproject.toml").read_text())["project"]
    assert not any(d.startswith(("pin", "example-robot-data")) for d in project["dependencies"])
    bench = project["optional-dependencies"]["bench"]
    assert any(d.startswith("pin") for d in bench) and any(d.startswith("example-robot-data") for d in bench)
    for path in (checkout / "mmbc_casadi").rglob("*.py"):
        lines = path.read_text().splitlines()
        assert not any(line.startswith(("import pinocchio", "from pinocchio")) for line in lines), path


def test_the_figure_and_tables_from_results(tmp_path):
    """The tables and the figure (both panels) from made-up results of the shape measure_arm and growth_sweep
    return."""
    def method(ns):
        return {"ns": ns, "iqr_ns": ns / 10, "ratio_to_symbolic_c": 1.0, "accuracy": {"max": 1e-15, "median": 0.0},
                "valgrind_instructions": 10 * ns, "casadi_instructions": 100, "generate_s": 0.1, "compile_s": 1.0,
                "cached_build": False, "c_bytes": 1000, "text_bytes": 500}

    arms = [{"arm": f"arm{n}", "n": n, "source": "test", "reference": "symbolic", "fd_source": "test", "skipped": {},
             "methods": {"symbolic-c": method(10.0 * n ** 3), "pin-cpp": method(300.0 * n), "pin-py": method(2e3 + n)}}
            for n in (3, 6, 7)]
    fits = lin.growth(arms)
    assert fits["pin-cpp"]["against"] == "symbolic-c" and fits["pin-py"]["against"] == "symbolic-py"
    ks = range(2, 8)
    points = {"symbolic-c": {k: {"ns": 10.0 * k ** 3, "instructions": 30.0 * k ** 3} for k in ks},
              "pin-cpp": {k: {"ns": 300.0 * k, "instructions": 900.0 * k} for k in ks}}
    sweep = {"arm": "arm7", "points": points}
    sweep["fits"] = {key: {w: lin.fit_growth({k: v[w] for k, v in pts.items()}) for w in ("ns", "instructions")}
                     for key, pts in sweep["points"].items()}
    path = lin.figure(arms, fits, sweep, tmp_path / "f.png", "test machine")
    assert path.stat().st_size > 10_000
    assert "| pin-cpp | 2.70 |" not in lin.growth_table(fits, [3, 6, 7])
    assert "| pin-cpp | 0.900 | 1.80 | 2.10 | 1.00 (n = 3, 6, 7) | symbolic-c: faster at n = 6, 7" in \
        lin.growth_table(fits, [3, 6, 7])
    assert "| symbolic-c | 0.2k / 0.080 us |" in lin.sweep_table(sweep)


def test_the_cli_offers_the_linearization_bench():
    from mmbc_casadi.cli import build_parser

    args = build_parser().parse_args(["bench", "linearization", "--figure", "f.png"])
    assert args.what == "linearization" and str(args.figure) == "f.png"


@needs_pin
def test_pinocchio_from_cpp_equals_pinocchio_from_python(puma, tmp_path):
    """The C++ wrapper (built against the pin wheel) gives Pinocchio's F' through the C driver and the loader.

    Its build takes minutes (Pinocchio's templates): the test uses a build ``mmbc bench linearization`` left in the
    kernel cache, and is skipped without one.
    """
    built = lin.build_pinocchio("linked", build=False)
    if built is None:
        pytest.skip("no cached build of codegen/pin_aba_derivatives.cpp (mmbc bench linearization makes one)")
    pm = lin.pin_model(puma)
    data = pm.createData()
    mfile = tmp_path / "model.txt"
    mfile.write_text(lin.model_text(puma, pm))
    st = np.stack([np.stack(puma.to_model(*s)) for s in states(lin.load_params("puma560"), 4)])
    sfile = lin.states_file(tmp_path / "s.txt", st)
    dumped = lin.c_dump(lin.build_driver(tmp_path), sfile, f"call:{built.library}:lin_pin_fp:{mfile}", 3)
    k = lin.bind(built.library, "lin_pin_fp", 3, ("q", "qd", "tau"), init=str(mfile))
    for i, s in enumerate(st):
        dq, dv, _ = PIN.computeABADerivatives(pm, data, *s)
        want = np.block([[np.zeros((3, 3)), np.eye(3)], [dq, dv]])
        for port, value in zip(("q", "qd", "tau"), s):
            k.inp[port][:] = value
        k()
        assert rel(dumped[i], want) < 1e-13 and rel(k.out["Fp"], want) < 1e-13


def test_the_build_table_names_a_missing_header_only_build():
    rows = {"symbolic-c -O1": {"ns": 190.0, "ratio": 1.0, "instructions": 3090.0, "compile_s": 0.3,
                              "cached_build": False}}
    text = lin.build_table([{"arm": "puma560", "n": 3, "rows": rows, "header_only_missing": True}])
    assert "| puma560 (n = 3) | symbolic-c -O1 | 0.190 | 1.00 | 3090 | 0.3 |" in text
    assert "run(pin_mode='header-only') builds it" in text
