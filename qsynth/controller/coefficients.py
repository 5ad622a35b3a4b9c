"""The controller's coefficients as one vector, and its per-sample step with that vector as an input (what the C export and the simulation both run)."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from qsynth.controller.twodof import BLOCK_ORDER, TwoDOFController, _step_expr
from qsynth.core.errors import ExportError

__all__ = ['block_orders', 'coefficient_layout', 'coefficient_vector', 'write_coefficients', 'parametric_step']


_MATRICES = ("F", "G", "H", "J")
#: The entries a saturated controller (``u_max`` set) adds after J: K (nx×1, the state update per
#: unit of ``ū − u``) and the limit u_max (1×1).
_LIMIT_MATRICES = ("K", "u_max")


def _matrices(controller: TwoDOFController) -> tuple:
    """The matrices of ``controller``'s coefficient vector, in order."""
    return _MATRICES + (_LIMIT_MATRICES if controller.u_max is not None else ())


# -- the coefficient vector ---------------------------------------------------------------------
def block_orders(controller: TwoDOFController) -> dict:
    """``{block: order}`` in :data:`BLOCK_ORDER` (the header names them; NX is their sum)."""
    return {b: controller.blocks[b].n for b in BLOCK_ORDER}


def coefficient_layout(controller: TwoDOFController) -> dict:
    """``{"F": (offset, rows, cols), …}`` of the flat coefficient vector.

    The matrices of the step's lumped delta realization (:func:`qsynth.controller.realization.lumped_delta`):
    F (nx×nx), G (nx×2), H (3×nx), J (3×2), each stored column-major (CasADi's convention), and for
    a controller with an actuator limit K (nx×1) and u_max (1×1) after them. The layout depends on
    NX and on whether the controller has a limit only.
    """
    n = controller.nx
    out, off = {}, 0
    for m, (rows, cols) in zip(_matrices(controller), ((n, n), (n, 2), (3, n), (3, 2), (n, 1), (1, 1))):
        out[m] = (off, rows, cols)
        off += rows * cols
    return out


def _as_float32(x) -> np.ndarray:
    return np.asarray(x, dtype=float).astype(np.float32).astype(float)


def coefficient_vector(controller: TwoDOFController, like: TwoDOFController | None = None,
                       real: str = "double") -> np.ndarray:
    """The flat coefficient vector of ``controller`` in :func:`coefficient_layout` order.

    Parameters
    ----------
    controller : TwoDOFController
    like : TwoDOFController, optional
        The controller whose code was exported: the vector is checked to fit its layout (same NX).
    real : {"double", "float"}
        ``"float"``: the coefficients of the float32 variant, each rounded to nearest (F holds
        A − I, so no entry near 1 is rounded); returned as float64 numbers exactly representable
        in float32.

    Raises
    ------
    ExportError
        ``like`` is given and its NX differs from ``controller``'s, or one of the two has an actuator
        limit and the other not, or ``real`` is unknown.
    """
    if real not in ("double", "float"):
        raise ExportError(f"precision {real!r} must be 'double' or 'float'")
    if like is not None and like.nx != controller.nx:
        raise ExportError(f"a controller with NX = {controller.nx} does not fit the exported layout of NX = "
                          f"{like.nx}: export code for this controller instead")
    if like is not None and (like.u_max is None) != (controller.u_max is None):
        raise ExportError(f"a controller with u_max = {controller.u_max!r} does not fit the exported layout of "
                          f"a controller with u_max = {like.u_max!r}: export code for this controller instead")
    parts = [np.asarray(controller._num[m], dtype=float).reshape(-1, order="F") for m in _matrices(controller)]
    p = np.concatenate(parts)
    return _as_float32(p) if real == "float" else p


def write_coefficients(path, controller: TwoDOFController, like: TwoDOFController | None = None,
                       real: str = "double") -> Path:
    """Write :func:`coefficient_vector` as text, one number a line (``%.17g``), for ``test_driver -p``."""
    path = Path(path)
    np.savetxt(path, coefficient_vector(controller, like, real), fmt="%.17g")
    return path


def parametric_step(controller: TwoDOFController) -> ca.Function:
    """``casadi.Function(step, [x, r, q, p], [dx, u, xi, beta])`` with symbolic coefficients.

    Built by :func:`qsynth.controller.twodof._step_expr`, the definition behind
    :meth:`TwoDOFController.step` and :meth:`TwoDOFController.casadi_function` (which return
    ``x + dx``); ``p`` holds F, G, H, J (and K, u_max for a controller with an actuator limit: the
    step saturates the command) in :func:`coefficient_layout` order. The state update
    ``x⁺ = x + dx`` is left to the caller, so that the C code keeps it in the state's type.
    """
    layout = coefficient_layout(controller)
    n_p = sum(r * c for _, r, c in layout.values())
    nx = controller.nx
    x, r, q, p = ca.SX.sym("x", nx), ca.SX.sym("r"), ca.SX.sym("q"), ca.SX.sym("p", n_p)
    M = {m: ca.reshape(p[off:off + rows * cols], rows, cols) for m, (off, rows, cols) in layout.items()}
    try:
        dx, u, xi, beta = _step_expr(x, r, q, M)
    except KeyError as exc:
        raise ExportError(f"the controller's step reads the matrix {exc.args[0]!r}, which the export layout "
                          "does not carry") from exc
    return ca.Function("step", [x, r, q, p], [dx, u, xi, beta], ["x", "r", "q", "p"], ["dx", "u", "xi", "beta"])
