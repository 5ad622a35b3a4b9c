"""Where the R of ``qsynth design`` comes from: frequency-data and model files, or the perturbed plant.

:func:`deviation_source` returns the problem's R (one model or a model set) with a sentence
that names its source, the origin record of each model for the design file, and the true plant
when one is known (R from a perturbed plant), against which the command checks the closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsynth.app.options import DesignOptions
from qsynth.codegen.design_file import file_origin, perturbed_origin
from qsynth.core.data_files import read_frequency_data, read_model
from qsynth.core.errors import DataError
from qsynth.core.lti import is_stable
from qsynth.core.plant import JointPlant
from qsynth.models.plant_deviation import PerturbedPlant, deviation

__all__ = ["DeviationSource", "deviation_source", "read_r_model"]

#: true J / nominal J and true B / nominal B when --inertia / --damping are not given
DEFAULT_INERTIA, DEFAULT_DAMPING = 1.6, 1.2


@dataclass(frozen=True)
class DeviationSource:
    """The R of a design and where it came from.

    Attributes
    ----------
    R : model or list of models
        What :class:`~qsynth.synth.DesignProblem` takes (a list: a model set).
    text : str
        The source in words (printed as ``R``).
    origins : tuple of dict
        One origin record per model, in order (:mod:`qsynth.codegen.design_file`).
    true_plant : PerturbedPlant, control system or None
        The plant R was computed from (continuous: its rational form with the Padé delay); None
        for R from files.
    """

    R: object
    text: str
    origins: tuple[dict, ...]
    true_plant: object | None


def _complex(z: complex) -> str:
    return f"{z.real:.6g}" if z.imag == 0 else f"{z.real:.6g}{z.imag:+.6g}j"


def read_r_model(path, discrete: bool, ts: float):
    """R from a JSON model file, checked: the design's time base, and stable."""
    R = read_model(path)
    if discrete and R.nstates and not (R.dt not in (0, None) and R.dt is not True):
        raise DataError(f"--r-model {str(path)!r} holds a continuous model of R; add --continuous, or fit R "
                        f"in z ('qsynth identify --ts {ts:g}' writes a discrete model)")
    if R.nstates and not is_stable(R):
        eig = np.linalg.eigvals(np.asarray(R.A, float))
        if R.dt not in (0, None) and R.dt is not True:
            worst = complex(eig[np.argmax(np.abs(eig))])
            where = f"z = {_complex(worst)}, on or outside the unit circle"
        else:
            worst = complex(eig[np.argmax(eig.real)])
            where = f"{_complex(worst)}, not in the open left half-plane"
        raise DataError(f"the model of R in {str(path)!r} has a pole at {where}; R must be stable "
                        "(fit it again with 'qsynth identify')")
    return R


def _from_files(opts: DesignOptions, discrete: bool) -> DeviationSource:
    models, sources, origins = [], [], []
    for path in opts.r_data:
        models.append(read_frequency_data(path))
        sources.append(f"frequency data {path}")
        origins.append(file_origin("frequency data", path))
    for path in opts.r_model:
        models.append(read_r_model(path, discrete, opts.ts))
        sources.append(f"model {path}")
        origins.append(file_origin("model file", path))
    R = models[0] if len(models) == 1 else models
    text = sources[0] if len(sources) == 1 else f"model set of {len(sources)}: " + "; ".join(sources)
    return DeviationSource(R, text, tuple(origins), None)


def _perturbed(opts: DesignOptions, nominal) -> tuple[PerturbedPlant, float, float]:
    """The true plant: the nominal one with J and B scaled (``--plant-tf``: only delayed)."""
    if opts.plant_tf:
        if opts.inertia is not None or opts.damping is not None:
            raise DataError("--inertia/--damping scale J and B; with --plant-tf give R by --delay, --r-data or --r-model")
        return PerturbedPlant(nominal, opts.delay, ""), 1.0, 1.0
    inertia = DEFAULT_INERTIA if opts.inertia is None else opts.inertia
    damping = DEFAULT_DAMPING if opts.damping is None else opts.damping
    pert = PerturbedPlant(JointPlant(opts.kt, opts.J * inertia, opts.B * damping).tf, opts.delay,
                          f"J×{inertia:g}, B×{damping:g}, delay {opts.delay:g} s")
    return pert, inertia, damping


def deviation_source(opts: DesignOptions, factors, nominal, discrete: bool) -> DeviationSource:
    """R of the design: from ``--r-data`` / ``--r-model`` when given, else from the perturbed
    plant against ``factors`` (``nominal``: the nominal plant's transfer function), in z sampled
    exactly with its exact delay (``discrete``) or in s with the delay's Padé model."""
    if opts.r_data or opts.r_model:
        return _from_files(opts, discrete)
    pert, inertia, damping = _perturbed(opts, nominal)
    if discrete:
        R = deviation(factors, pert)  # exact ZOH sampling with the exact delay
        text = (f"perturbed plant (J×{inertia:g}, B×{damping:g}, delay {opts.delay * 1e3:g} ms exact), "
                f"sampled at Ts = {opts.ts:g} s")
        return DeviationSource(R, text, (perturbed_origin(inertia, damping, opts.delay, None, opts.ts),), pert)
    pade = opts.pade if opts.delay > 0 else None
    R = deviation(factors, pert, pade_order=pade)
    text = f"perturbed plant (J×{inertia:g}, B×{damping:g}, delay {opts.delay * 1e3:g} ms, Padé {opts.pade})"
    return DeviationSource(R, text, (perturbed_origin(inertia, damping, opts.delay, pade, None),), pert.rational(pade))
