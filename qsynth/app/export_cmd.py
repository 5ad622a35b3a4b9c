"""``qsynth export``: the C code of a design file, or of the reproduce job's joint-3 design."""

from __future__ import annotations

from pathlib import Path

from qsynth.codegen.c_export import ExportResult, export_c
from qsynth.codegen.c_source import check_name
from qsynth.codegen.design_file import load_design_file, read_controller
from qsynth.codegen.design_verify import verify_design
from qsynth.codegen.staging import target_directory
from qsynth.codegen.vectors import DEFAULT_VECTORS

__all__ = ['reproduce_design', 'design_file_design', 'export_command']


def reproduce_design(quick: bool = False):
    """The joint-3 controller and design that ``qsynth reproduce`` runs on the robot (Fig. 7–9)."""
    from qsynth.jobs.reproduce import joint3_design

    jd = joint3_design(quick=quick)
    ctrl = jd.setup.controller(3, jd.design.Q).inner
    fit = jd.ident.fits[3]
    description = (f"joint 3 of qsynth's simulated robot (reproduce: the paper's algorithm, filter corner "
                   f"{jd.cutoff:g} rad/s);\nR = order-{fit.order} stable rational fit of R identified on the robot "
                   f"(Q = 0, {jd.realizations} x 12 500 pairs, fit max rel. error {fit.rel_error:.3f});\n"
                   f"angles relative to the start position {jd.setup.config[2]:g} rad (encoder zeroed at power-up)")
    return ctrl, jd.design, description


def design_file_design(path):
    """The controller, the re-verified design and the header's description of a design file.

    The file is re-verified (:func:`qsynth.codegen.design_verify.verify_design`) before its
    controller is built from the certified Q; the description names the file by its path (made
    safe for a C comment by the export) and the SHA-256 of its bytes."""
    where = f"design file {str(path)!r}"
    d, digest = load_design_file(path)
    verified = verify_design(d, where)
    return read_controller(d, where, verified.Q), verified, f"design file {path} (sha256 {digest})"


def export_command(args) -> ExportResult:
    """``qsynth export --c DIR [--design design.json] [--name NAME] [--vectors N] [--quick] [--u-max U]``:
    the design file's controller (:func:`design_file_design`), or without ``--design`` the reproduce
    job's joint-3 design (:func:`reproduce_design`), with the actuator limit U when given
    (:meth:`~qsynth.controller.twodof.TwoDOFController.with_limit`); the name and the folder are
    checked first."""
    out = Path(args.c)
    n_vectors = DEFAULT_VECTORS if args.vectors is None else args.vectors
    name = check_name(args.name)
    target_directory(out)
    if args.design is not None:
        ctrl, design, description = design_file_design(args.design)
        what = f"design {args.design}"
    else:
        ctrl, design, description = reproduce_design(quick=getattr(args, "quick", False))
        what = "the joint-3 design of qsynth reproduce"
    u_max = getattr(args, "u_max", None)
    if u_max is not None:
        ctrl = ctrl.with_limit(u_max)
        what += f", u saturated to ±{u_max:g}"
    res = export_c(ctrl, out, name=name, design=design, description=description, n_vectors=n_vectors)
    print(f"exported      {what}: NX = {res.nx}, {res.n_coeffs} coefficients, Ts = {ctrl.Ts:g} s")
    for f in res.files:
        print(f"wrote         {f}")
    print(f"build & check cc -std=c99 -O2 -o {out / 'test_driver'} {out / 'test_driver.c'} {out / (res.name + '.c')} "
          f"{out / (res.name + '_casadi.c')} -lm && {out / 'test_driver'} {res.vectors}")
    return res
