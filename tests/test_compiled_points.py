"""The compiled per-frequency functions of the fixed-order NLP give the numbers of the SX ones."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from qsynth.synth import compiled_points
from qsynth.synth.fixed_order_structure import NLPStructure


def _functions():
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    e = ca.exp(x[0]) * p[0] / (1 + x[1] ** 2 + p[1] ** 2) + ca.sin(x[2]) * x[0]
    return {"h": ca.Function("qs_test_h", [x, p], [ca.hessian(e, x)[0]], {"cse": True}),
            "g": ca.Function("qs_test_g", [x, p], [ca.gradient(e, x)], {"cse": True})}


def test_compiled_functions_match_sx(tmp_path, monkeypatch):
    monkeypatch.setenv("QSYNTH_CACHE_DIR", str(tmp_path))
    sx = _functions()
    out = compiled_points.compiled(sx)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, p = rng.normal(size=3), rng.normal(size=2)
        for k in sx:
            np.testing.assert_array_equal(np.array(out[k](x, p)), np.array(sx[k](x, p)))


def test_switched_off_gives_the_sx_functions(monkeypatch):
    monkeypatch.setenv(compiled_points.JIT_ENV, "0")
    sx = _functions()
    out = compiled_points.compiled(sx)
    assert all(out[k] is sx[k] for k in sx)


@pytest.mark.parametrize("order", [1, 4])
def test_structure_same_numbers_compiled_or_not(order, tmp_path, monkeypatch):
    """The NLP's Hessian of the Lagrangian, Jacobian and gradient are the same compiled or evaluated
    by CasADi's virtual machine."""
    monkeypatch.setenv("QSYNTH_CACHE_DIR", str(tmp_path))
    built = {}
    for jit in ("1", "0"):
        monkeypatch.setenv(compiled_points.JIT_ENV, jit)
        built[jit] = NLPStructure(order, False, 6, 9, {}, False, False, None)
    s = built["1"]
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(1, 3, s.n_log), rng.normal(size=s.nx - s.n_log)])
    p = rng.uniform(0.5, 2.0, s.np)
    lam = rng.uniform(0, 1, s.ng)
    for name, args in (("hess_lag", (x, p, 1.0, lam)), ("jac_g", (x, p)), ("grad_f", (x, p))):
        a, b = (built[j].derivatives[name](*args) for j in ("1", "0"))
        a, b = ([ca.DM(v).full() for v in (r if isinstance(r, tuple) else (r,))] for r in (a, b))
        for u, v in zip(a, b):
            np.testing.assert_allclose(u, v, rtol=1e-13, atol=0)
