"""Where the float32 variant's error on ξ and β comes from (issue 13), source by source.

Run: ``uv run python benchmarks/float32_budget.py`` (``--help`` lists the options and runs nothing).

The controller and the metric are those of ``tests/test_export.py``: the paper's case 1, Q by
the paper's algorithm (corner 100 rad/s) against R from J×1.6, B×1.2, 0.6 ms; 1e5 test vectors
from :func:`qsynth.codegen.vectors.make_test_vectors` (closed loop, seed 0 = the test's); the error of a
signal is max |y − y_python| / max |y_python| over the record (the Python controller in double
is the reference, run open loop on the recorded r, q).

Rows:

0. double precision, in absolute terms: the Python controller and the same step with F = A − I
   stored (row 3) against an extended-precision (long double) evaluation of the step;
1. the exported float32 C code, compiled and run (what the test measures): since the step became
   the lumped realization of row 6 with its state in double, this is row 6's last line, exported;
2. the block-structured step that was exported before (A stored, coefficients rounded keeping each
   block's DC gain, :func:`_float_block`), emulated in numpy, one rounding per operation in
   CasADi's order (it reproduced that export's C output to the printed digits: u 1.09e-05,
   ξ 3.80e-04, β 8.24e-04 on seed 0); rows 3–5 switch its sources of error on and off one at a time;
3. the float32 coefficients alone (exact double arithmetic), as exported (A stored) and in
   delta form (F = A − I stored, x⁺ = x + F x + B v), each with the block's DC gain kept;
4. one block's state stored in float32, every other operation and coefficient exact double;
5. delta-form coefficients in float32 with growing parts of the arithmetic in double;
6. for comparison, a realization outside the exported block structure: the lumped controller
   (``TwoDOFController.as_statespace``, read off the same step) in real Schur form with its
   pole at z = 1 last, in delta form: exact double except that one state stored in float32 (the
   rounding no realization avoids), then *all* in float32, then float32 except the state, kept and
   accumulated (z += dz) in double — CasADi-generated C (the step in float), compiled and run.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                   help="test-vector seeds (default 0 1 2; 0 is the test's)")
    p.add_argument("--samples", type=int, default=100_000, help="samples per record (default 1e5, the issue's)")
    p.add_argument("--cc", default=None, help="C compiler (default: cc on PATH)")
    a = p.parse_args(argv)
    if a.samples < 1:
        p.error(f"--samples must be at least 1, got {a.samples}")
    return a


def design_a():
    import qsynth as qs

    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains, tau=qs.presets.TAU, tau_d=qs.presets.TAU_D)
    R = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3), pade_order=3)
    d = qs.synthesize(qs.DesignProblem(f, R), method="paper", cutoff=100.0)
    return qs.TwoDOFController.from_factors(f, d.Q), d


# -- the block-structured export's float32 coefficients (qsynth.codegen.c_export before the lumped step) ------
def _as_float32(x) -> np.ndarray:
    return np.asarray(x, dtype=float).astype(np.float32).astype(float)


def _dc_gain(A, B, C, D) -> float:
    """G(1) = D + C (I − A)⁻¹ B of a discrete block (its DC gain), in double precision."""
    n = A.shape[0]
    g = float(D[0, 0])
    if n:
        g += float((C @ np.linalg.solve(np.eye(n) - A, B))[0, 0])
    return g


def _ulp_step(x: float, k: int) -> float:
    """``x`` (a float32 value, ≠ 0) moved by ``k`` float32 units in the last place, away from 0 for k > 0."""
    bits = np.array([x], dtype=np.float32).view(np.int32)[0]
    return float(np.array([bits + k], dtype=np.int32).view(np.float32)[0])


#: Float32 coefficient search: each of two coefficients moves by at most this many units in the
#: last place (≤ 64 · 2⁻²³ ≈ 8e-6 relative: far below any effect on the block's dynamics).
_ULP_RANGE = 64


def _float_block(blk) -> tuple:
    """The block's A, B, C, D rounded to float32 so that its DC gain survives the rounding.

    Rounding alone moves G(1) = D + C (I − A)⁻¹ B by up to (|D| + |C (I−A)⁻¹ B|)·2⁻²⁴ plus the
    pole shift: ~1e-5 relative for N (pole 1.7e-3 from z = 1) and for Y⁻¹ = C_PID (its DC gain
    Kp is the difference of two terms ~190× larger). That matters: with Q(0) = Y(0)/N(0) the loop
    Y⁻¹ Q N has DC gain exactly 1, which is the disturbance observer's integral action;
    a 1e-5 error turns that integrator into a slow leak or a slow growth, and
    ξ, β drift off the double controller by ~1e-2 of their range over 1e5 samples.

    So after rounding, the non-zero entry of D, B or C with the most authority over G(1) (not
    N's D, which the step does not read) takes the whole correction (a change of the order of the
    rounding's DC error, ~1e-5 relative); then pairs of those entries are moved jointly by up to
    ``_ULP_RANGE`` float32 ulps to the values whose G(1), evaluated in double, is closest to
    the double-precision G(1). A stays plainly rounded (its rounding sets the poles); structural
    zeros stay zero. Blocks with a pole at z = 1 (Ki > 0 in C_PID: no finite DC gain) are rounded
    plainly.
    """
    A, B, C, D = (np.asarray(getattr(blk, m), float) for m in "ABCD")
    A2, B2, C2, D2 = (_as_float32(m) for m in (A, B, C, D))
    n = A.shape[0]
    if n and not np.linalg.cond(np.eye(n) - A) < 1e10:
        return A2, B2, C2, D2
    target = _dc_gain(A, B, C, D)
    g_plain = _dc_gain(A2, B2, C2, D2)
    out = {"B": B2.copy(), "C": C2.copy(), "D": D2.copy()}

    def free_coefficients():
        # G(1) is affine in each entry of D, B, C: (matrix, index, value, dG/dvalue) at the current point.
        h = np.linalg.solve(np.eye(n) - A2, out["B"]) if n else np.zeros((0, 1))  # (I − A)⁻¹ B
        v = out["C"] @ np.linalg.inv(np.eye(n) - A2) if n else np.zeros((1, 0))  # C (I − A)⁻¹
        fr = [("D", (0, 0), out["D"][0, 0], 1.0)] if (blk.name != "N" and out["D"][0, 0] != 0.0) else []
        for i in range(n):
            if out["C"][0, i] != 0.0:
                fr.append(("C", (0, i), out["C"][0, i], h[i, 0]))
            if out["B"][i, 0] != 0.0:
                fr.append(("B", (i, 0), out["B"][i, 0], v[0, i]))
        return fr

    free = free_coefficients()
    if not free:
        return A2, B2, C2, D2
    # 1. coarse: the coefficient with the most authority over G(1) takes the whole correction.
    m, pos, val, sens = max(free, key=lambda t: abs(t[2] * t[3]))
    if sens != 0.0:
        out[m][pos] = float(np.float32(val + (target - g_plain) / sens))
    # 2. fine: pairs of coefficients moved by up to ±_ULP_RANGE ulps, searched jointly.
    free = free_coefficients()
    g0 = _dc_gain(A2, out["B"], out["C"], out["D"])
    best = (abs(g0 - target), ())
    k = np.arange(-_ULP_RANGE, _ULP_RANGE + 1)
    steps = [np.array([_ulp_step(val, int(j)) for j in k]) - val for _, _, val, _ in free]
    for a in range(len(free)):
        for b in range(a, len(free)):
            da = free[a][3] * steps[a][:, None]
            db = free[b][3] * steps[b][None, :] if b != a else 0.0
            err = np.abs(g0 + da + db - target)
            ia, ib = np.unravel_index(np.argmin(err), err.shape)
            if err[ia, ib] < best[0]:
                best = (float(err[ia, ib]), ((a, k[ia]),) if b == a else ((a, k[ia]), (b, k[ib])))
    for idx, kk in best[1]:
        m, pos, val, _ = free[idx]
        out[m][pos] = _ulp_step(val, int(kk))
    if not abs(_dc_gain(A2, out["B"], out["C"], out["D"]) - target) <= abs(g_plain - target):
        return A2, B2, C2, D2  # the affine prediction misled (cross terms): keep plain rounding
    return A2, out["B"], out["C"], out["D"]


# -- float32 coefficients in delta form, DC gain kept (the same search as _float_block) ----
def _dc_delta(F, B, C, D):
    g = float(D[0, 0])
    if F.shape[0]:
        g -= float((C @ np.linalg.solve(F, B))[0, 0])
    return g


def float_block_delta(name, F, B, C, D):
    """F = A − I, B, C, D rounded to float32 so that G(1) = D − C F⁻¹ B survives (pairs of ulps)."""
    F2, B2, C2, D2 = (_as_float32(m) for m in (F, B, C, D))
    n = F.shape[0]
    if n and not np.linalg.cond(F) < 1e10:
        return F2, B2, C2, D2
    target, g_plain = _dc_delta(F, B, C, D), _dc_delta(F2, B2, C2, D2)
    out = {"B": B2.copy(), "C": C2.copy(), "D": D2.copy()}
    Fi = np.linalg.inv(F2) if n else np.zeros((0, 0))

    def free():
        h = -(Fi @ out["B"]) if n else np.zeros((0, 1))
        w = -(out["C"] @ Fi) if n else np.zeros((1, 0))
        fr = [("D", (0, 0), out["D"][0, 0], 1.0)] if (name != "N" and out["D"][0, 0] != 0.0) else []
        for i in range(n):
            if out["C"][0, i] != 0.0:
                fr.append(("C", (0, i), out["C"][0, i], h[i, 0]))
            if out["B"][i, 0] != 0.0:
                fr.append(("B", (i, 0), out["B"][i, 0], w[0, i]))
        return fr

    fr = free()
    if not fr:
        return F2, B2, C2, D2
    m, pos, val, sens = max(fr, key=lambda t: abs(t[2] * t[3]))
    if sens != 0.0:
        out[m][pos] = float(np.float32(val + (target - g_plain) / sens))
    fr = free()
    g0 = _dc_delta(F2, out["B"], out["C"], out["D"])
    best = (abs(g0 - target), ())
    k = np.arange(-_ULP_RANGE, _ULP_RANGE + 1)
    steps = [np.array([_ulp_step(val, int(j)) for j in k]) - val for _, _, val, _ in fr]
    for a in range(len(fr)):
        for b in range(a, len(fr)):
            err = np.abs(g0 + fr[a][3] * steps[a][:, None] + (fr[b][3] * steps[b][None, :] if b != a else 0.0) - target)
            ia, ib = np.unravel_index(np.argmin(err), err.shape)
            if err[ia, ib] < best[0]:
                best = (float(err[ia, ib]), ((a, k[ia]),) if b == a else ((a, k[ia]), (b, k[ib])))
    for idx, kk in best[1]:
        m, pos, val, _ = fr[idx]
        out[m][pos] = _ulp_step(val, int(kk))
    if not abs(_dc_delta(F2, out["B"], out["C"], out["D"]) - target) <= abs(g_plain - target):
        return F2, B2, C2, D2
    return F2, out["B"], out["C"], out["D"]


def coefficient_sets(ctrl):
    from qsynth.controller.twodof import BLOCK_ORDER

    plain64, plain32, delta64, delta32 = {}, {}, {}, {}
    for b in BLOCK_ORDER:
        blk = ctrl.blocks[b]
        A, B, C, D = (np.asarray(getattr(blk, m), float) for m in "ABCD")
        F = A - np.eye(blk.n)  # exact on this design: every diagonal entry lies in [0.5, 2] (Sterbenz)
        plain64[b], plain32[b] = (A, B, C, D), _float_block(blk)
        delta64[b], delta32[b] = (F, B, C, D), float_block_delta(b, F, B, C, D)
    return plain64, plain32, delta64, delta32


# -- the step, one rounding per operation ----------------------------------------------------------
def emulate(ctrl, coefs, r, q, *, delta, arith=None, state=None, inputs=np.float32):
    """_step_expr with each sum and product rounded to a chosen type, in the generated code's order.

    ``coefs[b]`` = (A or F = A − I, B, C, D) as stored (already rounded as wanted); ``arith`` maps
    "beta", "xi", "e", "u" (output equations) and each block name (its update F x + B v, or A x + B v)
    to a dtype (default float32); ``state`` maps block names to the dtype the state is stored in
    (default: that of the block's update). Returns y (n × 3: u, ξ, β).
    """
    from qsynth.controller.twodof import BLOCK_ORDER

    f32 = np.float32
    arith = {k: f32 for k in ("beta", "xi", "e", "u", *BLOCK_ORDER)} | (arith or {})
    state = {b: arith[b] for b in BLOCK_ORDER} | (state or {})
    xs = {b: np.zeros(ctrl.blocks[b].n, state[b]) for b in BLOCK_ORDER}

    def dot(t, c, x, s=None):
        s = t(0) if s is None else s
        for j in range(len(x)):
            s = t(s + t(t(c[0, j]) * t(x[j])))
        return s

    n = len(r)
    y = np.empty((n, 3))
    cN, cD, cQ, cX, cY = (coefs[b] for b in BLOCK_ORDER)
    for k in range(n):
        rk, qk = inputs(r[k]), inputs(q[k])
        t = arith["beta"]
        beta = t(t(dot(t, cD[2], xs["D"]) + t(t(cD[3][0, 0]) * t(qk))) - dot(t, cN[2], xs["N"]))
        t = arith["xi"]
        xi = t(t(rk) - t(dot(t, cQ[2], xs["Q"]) + t(t(cQ[3][0, 0]) * t(beta))))
        t = arith["e"]
        e = t(t(xi) - t(dot(t, cX[2], xs["X"]) + t(t(cX[3][0, 0]) * t(qk))))
        t = arith["u"]
        u = t(dot(t, cY[2], xs["Yinv"]) + t(t(cY[3][0, 0]) * t(e)))
        v = {"N": u, "D": qk, "Q": beta, "X": qk, "Yinv": e}
        for b in BLOCK_ORDER:
            t, st = arith[b], state[b]
            A_, B_ = coefs[b][0], coefs[b][1]
            x = xs[b]
            xn = np.empty(len(x), st)
            for i in range(len(x)):
                s = t(0)
                for j in range(len(x)):
                    s = t(s + t(t(A_[i, j]) * t(x[j])))
                s = t(s + t(t(B_[i, 0]) * t(v[b])))
                xn[i] = st(st(x[i]) + st(s)) if delta else st(s)
            xs[b] = xn
        y[k] = (u, xi, beta)
    return y


# -- the lumped controller in real Schur form, all float32, as CasADi-generated C -------------------
_LUMPED_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include "lumped.h"
/* STATE_T: the type the state is kept and accumulated in (z += dz); the step itself is float. */
int main(int argc, char **argv)
{
    long n, k;
    int i;
    FILE *fi, *fp, *fo;
    double *in, pd[NP];
    float p[NP], z[NZ], dz[NZ], r, q, y[3];
    STATE_T zs[NZ];
    if (argc != 5) return 2;
    n = atol(argv[1]);
    fi = fopen(argv[2], "rb"); fp = fopen(argv[3], "rb"); fo = fopen(argv[4], "wb");
    in = malloc(2 * n * sizeof *in);
    if (!fi || !fp || !fo || !in || fread(in, sizeof *in, 2 * n, fi) != (size_t)(2 * n)
        || fread(pd, sizeof *pd, NP, fp) != NP) return 2;
    for (i = 0; i < NP; ++i) p[i] = (float)pd[i];
    for (i = 0; i < NZ; ++i) zs[i] = 0;
    for (k = 0; k < n; ++k) {
        const float *arg[4];
        float *res[4];
        double yd[3];
        r = (float)in[2 * k];
        q = (float)in[2 * k + 1];
        for (i = 0; i < NZ; ++i) z[i] = (float)zs[i];
        arg[0] = z; arg[1] = &r; arg[2] = &q; arg[3] = p;
        res[0] = dz; res[1] = &y[0]; res[2] = &y[1]; res[3] = &y[2];
        lumped_step(arg, res, 0, 0, 0);
        for (i = 0; i < NZ; ++i) zs[i] = zs[i] + (STATE_T)dz[i];
        for (i = 0; i < 3; ++i) yd[i] = y[i];
        fwrite(yd, sizeof *yd, 3, fo);
    }
    fclose(fo);
    return 0;
}
"""


def lumped_schur(ctrl):
    """(F, G, H, J): z⁺ = z + F z + G [r; q], [u; ξ; β] = H z + J [r; q], the pole at z = 1 last."""
    import scipy.linalg as sl

    ss = ctrl.as_statespace()
    A, B, C, D = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
    T, Z, _ = sl.schur(A, output="real", sort=lambda re, im: abs(complex(re, im) - 1.0) > 1e-6)
    return T - np.eye(A.shape[0]), Z.T @ B, C @ Z, D


def lumped_integrator_only(ctrl, r, q):
    """The Schur realization in exact double except its last state, the pole at z = 1, stored in float32."""
    F, G, H, J = lumped_schur(ctrl)
    z = np.zeros(F.shape[0])
    y = np.empty((r.size, 3))
    for k in range(r.size):
        w = np.array([r[k], q[k]])
        y[k] = H @ z + J @ w
        z = z + (F @ z + G @ w)
        z[-1] = float(np.float32(z[-1]))
    return y


def run_lumped_c(ctrl, r, q, cc, tmp: Path, state: str = "float"):
    """The Schur realization as CasADi-generated float C; the state kept in ``state`` (float or double)."""
    import casadi as ca

    F, G, H, J = lumped_schur(ctrl)
    n = F.shape[0]
    z, rs, qs_, p = ca.SX.sym("z", n), ca.SX.sym("r"), ca.SX.sym("q"), ca.SX.sym("p", n * n + 2 * n + 3 * n + 6)
    o = 0
    Fs = ca.reshape(p[o:o + n * n], n, n); o += n * n
    Gs = ca.reshape(p[o:o + 2 * n], n, 2); o += 2 * n
    Hs = ca.reshape(p[o:o + 3 * n], 3, n); o += 3 * n
    Js = ca.reshape(p[o:o + 6], 3, 2)
    w = ca.vertcat(rs, qs_)
    y = Hs @ z + Js @ w
    fun = ca.Function("lumped_step", [z, rs, qs_, p], [Fs @ z + Gs @ w, y[0], y[1], y[2]])
    cg = ca.CodeGenerator("lumped.c", {"with_header": True, "casadi_real": "float", "casadi_int": "int",
                                       "main": False, "mex": False, "with_export": False, "include_math": True})
    cg.add(fun)
    cg.generate(str(tmp) + "/")
    pvec = np.concatenate([m.reshape(-1, order="F") for m in (F, G, H, J)]).astype(np.float32).astype(float)
    (tmp / "main.c").write_text(f"#define NP {pvec.size}\n#define NZ {n}\n#define STATE_T {state}\n" + _LUMPED_MAIN)
    exe = tmp / f"lumped_{state}"
    subprocess.run([cc, "-std=c99", "-O2", "-I", str(tmp), str(tmp / "main.c"), str(tmp / "lumped.c"), "-o", str(exe)],
                   check=True, capture_output=True)
    np.column_stack([r, q]).astype(float).tofile(tmp / "in.bin")
    pvec.tofile(tmp / "p.bin")
    subprocess.run([str(exe), str(len(r)), str(tmp / "in.bin"), str(tmp / "p.bin"), str(tmp / "out.bin")], check=True)
    return np.fromfile(tmp / "out.bin").reshape(-1, 3)


def integrator_mode(ctrl, r, q) -> None:
    """The lumped controller's pole at z = 1 and how much each block state weighs in its coordinate."""
    from qsynth.controller.twodof import BLOCK_ORDER

    ss = ctrl.as_statespace()
    A, C = np.asarray(ss.A, float), np.asarray(ss.C, float)
    lam, V = np.linalg.eig(A)
    i = int(np.argmin(np.abs(lam - 1.0)))
    v, w = np.real(V[:, i]), np.real(np.linalg.inv(V)[i])  # right and left eigenvectors, w v = 1
    X = np.empty((r.size, ctrl.nx))
    x = ctrl.initial_state()
    for k in range(r.size):
        X[k] = x
        x, *_ = ctrl.step(x, r[k], q[k])
    names = [f"{b}[{j}]" for b in BLOCK_ORDER for j in range(ctrl.blocks[b].n)]
    zmax = float(np.max(np.abs(X @ w)))
    print(f"lumped pole nearest 1: 1 {np.real(lam[i]) - 1:+.2e}; its coordinate z = w x reaches |z| = {zmax:.3g}, "
          "built from block states weighing max |w_j x_j| = "
          + ", ".join(f"{nm} {abs(wj) * m:.3g}" for nm, wj, m in zip(names, w, np.max(np.abs(X), axis=0))))
    cv = C @ v
    print(f"its share of the outputs, max |(C v)_y z|: u {abs(cv[0]) * zmax:.3g}, xi {abs(cv[1]) * zmax:.3g}, "
          f"beta {abs(cv[2]) * zmax:.3g}\n")


def double_rows(ctrl, delta64, plain64, r, q, ref) -> None:
    """Double precision: how far the Python controller, and the same step with F = A − I stored, are
    from an extended-precision (long double) evaluation, in absolute terms."""
    from qsynth.controller.twodof import BLOCK_ORDER

    L = np.longdouble
    if np.finfo(L).eps >= np.finfo(float).eps:
        print("double rows skipped: long double is no wider than double on this platform\n")
        return
    ext = {k: L for k in ("beta", "xi", "e", "u", *BLOCK_ORDER)}
    c_ext = {b: tuple(np.asarray(m, L) for m in plain64[b]) for b in BLOCK_ORDER}
    ref_ext = emulate(ctrl, c_ext, r, q, delta=False, arith=ext, inputs=L)
    d64 = {k: np.float64 for k in ext}
    y_delta = emulate(ctrl, delta64, r, q, delta=True, arith=d64, inputs=np.float64)
    for label, y in (("0  Python controller (double), off long double", ref),
                     ("0  F = A - I stored, double, off long double", y_delta),
                     ("0  F = A - I stored, double, off the Python controller", None)):
        y = y if y is not None else y_delta
        base = ref_ext if "long double" in label else ref
        e = np.max(np.abs(np.asarray(y, float) - np.asarray(base, float)), axis=0)
        print(f"{label:<62} abs: u {e[0]:.2e}  xi {e[1]:.2e}  beta {e[2]:.2e}")
    print()


def main(argv=None) -> int:
    args = parse_args(argv)
    cc = args.cc or shutil.which("cc")
    if not cc:
        print("float32_budget: no C compiler ('cc') on PATH; give one with --cc", file=sys.stderr)
        return 2
    from qsynth.controller.twodof import BLOCK_ORDER
    from qsynth.codegen.c_export import export_c
    from qsynth.codegen.driver import compile_command
    from qsynth.codegen.vectors import make_test_vectors

    f32, f64 = np.float32, np.float64
    ctrl, design = design_a()
    plain64, plain32, delta64, delta32 = coefficient_sets(ctrl)
    ALL = ("beta", "xi", "e", "u", *BLOCK_ORDER)
    D64 = {k: f64 for k in ALL}
    S64 = {b: f64 for b in BLOCK_ORDER}
    upd64 = {b: f64 for b in BLOCK_ORDER}
    rows = [
        ("2  block step as formerly exported (A stored, all float32)",
         lambda r, q: emulate(ctrl, plain32, r, q, delta=False)),
        ("3  float32 coefficients, A stored, double arithmetic*",
         lambda r, q: emulate(ctrl, plain32, r, q, delta=False, arith=D64)),
        ("3  float32 coefficients, F = A - I stored, double arithmetic*",
         lambda r, q: emulate(ctrl, delta32, r, q, delta=True, arith=D64)),
    ]
    for b in ("Yinv", "N", "Q", "D"):
        rows.append((f"4  only {b}'s state stored in float32 (rest exact double)",
                     lambda r, q, b=b: emulate(ctrl, delta64, r, q, delta=True, arith=D64, state=S64 | {b: f32},
                                               inputs=f64)))
    rows += [
        ("5  F stored, all float32", lambda r, q: emulate(ctrl, delta32, r, q, delta=True)),
        ("5  F stored, state in double", lambda r, q: emulate(ctrl, delta32, r, q, delta=True, state=S64)),
        ("5  F stored, state and updates in double",
         lambda r, q: emulate(ctrl, delta32, r, q, delta=True, arith=upd64)),
        ("5  F stored, state, updates, beta, xi in double",
         lambda r, q: emulate(ctrl, delta32, r, q, delta=True, arith=upd64 | {"beta": f64, "xi": f64})),
        ("5  F stored, all double*",
         lambda r, q: emulate(ctrl, delta32, r, q, delta=True, arith=D64)),
    ]
    print(f"controller: paper case 1, corner 100 rad/s (tests/test_export.py); NX = {ctrl.nx}; {args.samples} samples")
    print("error of a signal: max |y - y_python| / max |y_python| over the record; * inputs r, q rounded to float32\n")
    w = max(len(k) for k, _ in rows) + 2
    with tempfile.TemporaryDirectory(prefix="qsynth_f32_") as tmp:
        tmp = Path(tmp)
        for seed in args.seeds:
            vec = make_test_vectors(ctrl, args.samples, seed)
            r, q = vec["r"], vec["q"]
            ref = np.column_stack([vec["u"], vec["xi"], vec["beta"]])
            scale = np.max(np.abs(ref), axis=0)

            def line(label, y):
                e = np.max(np.abs(y - ref), axis=0) / scale
                print(f"{label:<{w}} u {e[0]:.2e}  xi {e[1]:.2e}  beta {e[2]:.2e}", flush=True)

            print(f"seed {seed}: max |u| {scale[0]:.4g}, max |xi| {scale[1]:.4g}, max |beta| {scale[2]:.4g}")
            if seed == args.seeds[0]:
                integrator_mode(ctrl, r, q)
            d = tmp / f"s{seed}"
            res = export_c(ctrl, d / "code", design=design, n_vectors=10)
            np.savetxt(d / "v.csv", np.column_stack([np.arange(r.size), r, q, ref]), delimiter=",",
                       header="k,r,q,u,xi,beta", comments="", fmt=["%d"] + ["%.17g"] * 5)
            exe = d / "drv32"
            subprocess.run(compile_command(res, exe, f32=True, cc=cc), check=True, capture_output=True)
            subprocess.run([str(exe), str(d / "v.csv"), "-o", str(d / "o.csv")], check=True, capture_output=True)
            if seed == args.seeds[0]:
                double_rows(ctrl, delta64, plain64, r, q, ref)
            line("1  exported float32 C (lumped, state in double)", np.loadtxt(d / "o.csv", delimiter=",", skiprows=1)[:, 1:])
            for label, fn in rows:
                line(label, fn(r, q))
            line("6  lumped real Schur, only the z = 1 state in float32", lumped_integrator_only(ctrl, r, q))
            (d / "lumped").mkdir()
            line("6  lumped real Schur, F stored, all float32 (C)", run_lumped_c(ctrl, r, q, cc, d / "lumped"))
            line("6  lumped real Schur, F stored, float32 but the state (C)",
                 run_lumped_c(ctrl, r, q, cc, d / "lumped", state="double"))
            print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
