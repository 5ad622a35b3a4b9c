"""The comment at the top of an export's API header: what the code is, how it was generated, the
design and certificate it carries (:mod:`qsynth.codegen.design_claim`), the coefficient layout and
how to use and build it.

Every line, whatever its source (a design's values, the factors' description, the caller's free
text), passes :func:`comment_safe`, so the comment can neither close itself nor open another.
"""

from __future__ import annotations

from importlib import metadata

import casadi as ca
import control as ct
import numpy as np

from qsynth.codegen.design_claim import Claim
from qsynth.controller.coefficients import block_orders
from qsynth.controller.twodof import BLOCK_ORDER, TwoDOFController
from qsynth.core.errors import ExportError
from qsynth.core.lti import as_ss, is_discrete, zpk_string

__all__ = ["comment_safe", "header_comment"]


def comment_safe(text) -> str:
    """``text`` as it may stand on one line of a C block comment.

    Printable ASCII is kept; any other character (a control character, a line break, anything
    outside ASCII) is written as ``<U+XXXX>``. The character pairs that end or (with
    ``-Wcomment``) disturb a comment are broken by a space: ``*/`` → ``* /``, ``/*`` → ``/ *``,
    and ``??`` → ``? ?`` (no trigraph, so no ``??/`` line splice); a final backslash (a line
    splice) is written ``<U+005C>``. The result can neither close the comment nor open another.
    """
    out = "".join(c if " " <= c <= "~" else f"<U+{ord(c):04X}>" for c in str(text))
    for pair, broken in (("*/", "* /"), ("/*", "/ *"), ("??", "? ?")):
        while pair in out:
            out = out.replace(pair, broken)
    if out.endswith("\\"):
        out = out[:-1] + "<U+005C>"
    return out


def _limit_lines(controller: TwoDOFController, name: str) -> list[str]:
    """The actuator-limit lines (the saturation and the observer's conditioning); none without a limit."""
    if controller.u_max is None:
        return []
    where = f"p[{name.upper()}_OFF_U_MAX]"
    return [f"Limit      : u saturated to +-u_max = {controller.u_max:.10g} inside the step ({where});",
            "             N is driven by the saturated command (beta = D q - N u_sat): with du = u_sat - u,",
            "             u = u_sat and x+ = x + (F x + G [r; q] + K du), so the observer does not wind up", ""]


def _describe_factors(controller: TwoDOFController) -> list[str]:
    """The plant and controller lines: the joint plant and PID gains when the factors record them,
    else both as transfer functions."""
    info = getattr(controller.factors, "info", {}) or {}
    lines = [f"Plant      : P = {_tf_string(controller.factors.plant)}"]
    if info.get("kind") == "pid":
        lines[0] = f"Plant      : {info['plant']}"
        lines.append(f"PID        : {info['gains']}; factor time constant tau = {info['tau']:g} s (paper eq. 15)")
    else:
        lines.append(f"Controller : C0 = {_tf_string(controller.factors.controller)}")
    return lines


def _tf_string(sys) -> str:
    """``(num) / (den)`` with the variable named: coefficients of descending powers of s or of z."""
    tf = ct.tf(sys)
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], float), "f")
    var = "z (discrete)" if is_discrete(tf) else "s"
    return (f"({', '.join(f'{v:.6g}' for v in num)}) / ({', '.join(f'{v:.6g}' for v in den)})  "
            f"[coefficients of descending powers of {var}]")


def _q_text(Q, zpk: str, Ts: float) -> str:
    """The Q line: zeros and poles, in the z-plane for a discrete Q, in the s-plane for a continuous one."""
    if is_discrete(as_ss(Q)):
        return f"Q          : {zpk}  [Q(z): zeros and poles in the z-plane, Ts = {Ts:g} s]"
    return (f"Q          : {zpk}  [Q(s): zeros and poles in the s-plane, continuous design; the code runs its "
            f"discretization at Ts]")


def _precision_lines(real: str, state_real: str) -> list[str]:
    """The precision line(s) of a variant: ``real`` its arithmetic, ``state_real`` its state's type."""
    if real == "double":
        return ["Precision  : double"]
    if state_real == "double":
        return ["Precision  : MIXED: coefficients, inputs, outputs and the step's arithmetic (F x + G w,",
                "             H x + J w) in float; the state x and its accumulation x += dx in double",
                "             (with the state in float, beta's error on the tested design left no",
                "             margin to issue 13's 1e-4; qsynth README, C export)"]
    return ["Precision  : float throughout (coefficients rounded to nearest; the state in float)"]


def _qsynth_version() -> str:
    """The installed qsynth distribution's version (the header names it)."""
    try:
        return metadata.version("qsynth")
    except metadata.PackageNotFoundError as exc:
        raise ExportError("qsynth has no installed package metadata, so the header cannot name its version: "
                          "install it (uv sync, or pip install of the project)") from exc


def header_comment(controller: TwoDOFController, cert: Claim | None, description: str | None, real: str,
                   name: str, layout, state_real: str) -> str:
    """The block comment of the API header ``name.h`` (ending in a line break).

    Parameters
    ----------
    controller : TwoDOFController
    cert : Claim or None
        The design's claim (:func:`qsynth.codegen.design_claim.design_claim`); None: the header says
        that the code certifies nothing.
    description : str or None
        Free text, one ``Context`` line per line.
    real, state_real : str
        The C types of the variant's arithmetic and of its state.
    name : str
        The variant's checked C prefix.
    layout : mapping
        The coefficient layout (:func:`qsynth.controller.coefficients.coefficient_layout`).
    """
    version = _qsynth_version()
    orders = block_orders(controller)
    lines = [
        f"{name}: discrete two-degrees-of-freedom controller (a PID loop extended by a disturbance",
        "observer; Shin, Fujiune, Suzuki, Okuma, Yamada, Fig. 2/4, eq. 7-8), one sample per call:",
        "",
        "    beta = D q - N u,    xi = r - Q beta,    u = Y^-1 (xi - X q)",
        "",
        f"Generated by qsynth {version} with CasADi {ca.__version__} from the step definition the",
        "Python simulation runs (qsynth.controller.twodof._step_expr), coefficients as an input: the lumped",
        "controller [r, q] -> [u, xi, beta], a pole at z = 1 (the observer's integral action), if any,",
        "its own last state, the others in Gramian-balanced coordinates, delta form with F = A - I stored:",
        "",
        "    [u; xi; beta] = H x + J [r; q],    x+ = x + (F x + G [r; q])",
        "",
        *_limit_lines(controller, name),
        *_precision_lines(real, state_real),
        f"Sampling   : Ts = {controller.Ts:.10g} s; N by ZOH, D, Q, X, Y^-1 by "
        + ", ".join(sorted({controller.blocks[b].method for b in BLOCK_ORDER if b != "N"})),
        *_describe_factors(controller),
    ]
    if cert is None:
        lines += [_q_text(controller.Q, zpk_string(controller.Q), controller.Ts),
                  "Design     : none given; this code certifies nothing about robust stability"]
    else:
        how = "exact (Hamiltonian)" if cert.exact else \
            "bounded on the data (the fit exact, the data with their coherence radius, outside the band assumed)"
        lines += [f"Design     : method {cert.method}, order {cert.order}, status {cert.status}",
                  _q_text(cert.Q, cert.zpk, controller.Ts),
                  f"Certificate: ||R Q||inf = {cert.rs_norm:.4f} {how}, bound {cert.bound:.3g} (1 - margin),",
                  *(f"             {line}" for line in cert.against),
                  "             for Q as designed (small gain, paper eq. 9); sufficient, not necessary"]
    if description:
        lines += [f"Context    : {line}" if i == 0 else f"             {line}"
                  for i, line in enumerate(str(description).splitlines())]
    lines += [
        "Blocks     : " + ", ".join(f"{b} {orders[b]}" for b in BLOCK_ORDER) + f" states (NX = {controller.nx})",
        "Signals    : r reference angle, q measured angle (same units and zero as the design; the",
        "             simulated robot zeroes both at the start position), u command, xi, beta",
        "",
        "Coefficient vector p (column-major matrices, offsets in elements):",
    ]
    for key, (off, rows, cols) in layout.items():
        if rows * cols:
            lines.append(f"    {key:<8} offset {off:>4}  {rows} x {cols}")
    lines += ["(the state x is the realization's, not the blocks': a coefficient vector of another design",
              " with the same NX fits the layout; switch to it from a reset state, " + f"{name}_init.)",
              "",
              f"Use: {name}_coeffs c = {name}_default_coeffs;   (a copy: replace c.p[] to retune)",
              f"     {name}_state s; {name}_init(&s);",
              f"     every Ts: {name}_step(&c, &s, r, q, &u, &xi, &beta);",
              f"Build: cc -std=c99 -O2 -c {name}.c {name}_casadi.c   (links with -lm only)"]
    body = "\n".join((" * " + comment_safe(ln.rstrip())).rstrip() for ln in lines)  # every line, whatever its source
    return "/*\n" + body + "\n */\n"
