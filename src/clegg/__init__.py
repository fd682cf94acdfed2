"""clegg: reset control systems with describing functions, H_beta stability and
sampled-data simulation under quantization and time regularization."""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Where each public name lives: ``{module (relative to clegg): names}``. ``import clegg`` imports
#: none of them (so that it, and the command line's ``--help`` and ``--version``, start quickly);
#: a name is imported on first use (``clegg.simulate``, ``from clegg import Loop``; also
#: ``clegg.__version__``, read from the installed package's metadata).
_EXPORTS = {
    "_version": ("__version__",),
    "analysis.bands": ("DegradedBand", "degraded_band", "measured_degraded_band"),
    "analysis.closed_loop": ("ClosedLoopHOSIDF", "PredictionWarning", "closed_loop_hosidf"),
    "analysis.describing": ("DescribingResponse", "describing_response", "hosidf", "sidf", "sidf_frd", "theta"),
    "analysis.margins": ("LoopMargins", "loop_grid", "loop_margins", "open_loop"),
    "analysis.stability": ("HBetaResult", "ThetaNResult", "closed_loop_matrix", "hbeta", "theta_n_test"),
    "controller": ("ControllerRealization", "ResetController", "as_controller", "cglp_pid", "linear_controller",
                   "pid"),
    "arithmetic": ("FixedPoint", "FixedPointOverflowWarning", "FixedPointWarning"),
    "design.cglp_pid": ("DesignError", "DesignResult", "DesignWarning", "design_cglp_pid"),
    "design.identify": ("FRFEstimate", "IdentificationWarning", "TFFit", "chirp", "excitation_kind", "fit_tf",
        "frf_estimate"),
    "design.synthesis": ("SynthesisResult", "SynthesisWarning", "synthesize"),
    "design.tuning": ("RobustTRChoice", "TRTuning", "tune_time_regularization"),
    "design.wordlength": ("SignalRanges", "WordLengthChoice", "WordLengthWarning", "choose_fixed_point",
        "signal_ranges"),
    "elements": ("ResetElement", "cglp", "cglp2", "clegg_integrator", "gfore", "gsore", "pi_ci"),
    "export": ("CExport", "ControllerState", "ControllerStepper", "OpCount", "export_c"),
    "frf": ("load_frf",),
    "loop": ("Loop", "SampledStability"),
    "lti": ("MeasuredResponse",),
    "reset_law": ("Hysteresis", "ResetBand", "SectorReset", "ZeroCrossing"),
    "results": ("ResultFileError",),
    "scale.cluster": ("ClusterError", "dask_executor", "warm_workers"),
    "scale.robustness": ("MonteCarloResult", "SampleTable", "SpecMask", "monte_carlo"),
    "scale.sweeps": ("SweepResult", "sweep"),
    "scale.uncertainty": ("Distribution", "Uncertainty"),
    "sensor": ("Noise", "Quantizer", "Sensor", "quantize", "uniform_noise", "white_noise"),
    "simulation": ("ConvergenceWarning", "DivergenceWarning", "OpenLoopResult", "SimulationResult", "simulate",
        "simulate_open_loop"),
    "simulation.multitone": ("MultitoneSensitivity", "multitone_sensitivity"),
    "simulation.setpoint": ("SetPoint", "SetpointPerformance", "point_to_point", "scan", "setpoint_performance"),
    "simulation.metrics": ("CumulativePSD", "PseudoSensitivity", "cumulative_psd", "error_cpsd",
        "pseudo_sensitivity", "quantization_floor_db"),
    "simulation.steady": ("SteadyState",),
    "timereg": ("TimeRegularization", "TimeRegularizationWarning", "df_validity", "hold_samples", "rho_for"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name):
    """Import a public name (or a subpackage such as ``clegg.systems``) on first use."""
    module = _WHERE.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
        globals()[name] = value
        return value
    if not name.startswith("_"):
        try:
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":  # the subpackage exists but lacks a dependency
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


if TYPE_CHECKING:  # the same names, for type checkers and readers (``_EXPORTS`` is what runs)
    from ._version import __version__ as __version__
    from .analysis.bands import DegradedBand, degraded_band, measured_degraded_band
    from .analysis.closed_loop import ClosedLoopHOSIDF, PredictionWarning, closed_loop_hosidf
    from .analysis.describing import DescribingResponse, describing_response, hosidf, sidf, sidf_frd, theta
    from .analysis.margins import LoopMargins, loop_grid, loop_margins, open_loop
    from .analysis.stability import HBetaResult, ThetaNResult, closed_loop_matrix, hbeta, theta_n_test
    from .arithmetic import FixedPoint, FixedPointOverflowWarning, FixedPointWarning
    from .controller import ControllerRealization, ResetController, as_controller, cglp_pid, linear_controller, pid
    from .design.cglp_pid import DesignError, DesignResult, DesignWarning, design_cglp_pid
    from .design.identify import FRFEstimate, IdentificationWarning, TFFit, chirp, excitation_kind, fit_tf, frf_estimate
    from .design.synthesis import SynthesisResult, SynthesisWarning, synthesize
    from .design.tuning import RobustTRChoice, TRTuning, tune_time_regularization
    from .design.wordlength import SignalRanges, WordLengthChoice, WordLengthWarning, choose_fixed_point, signal_ranges
    from .elements import ResetElement, cglp, cglp2, clegg_integrator, gfore, gsore, pi_ci
    from .export import CExport, ControllerState, ControllerStepper, OpCount, export_c
    from .frf import load_frf
    from .loop import Loop, SampledStability
    from .lti import MeasuredResponse
    from .reset_law import Hysteresis, ResetBand, SectorReset, ZeroCrossing
    from .results import ResultFileError
    from .scale.cluster import ClusterError, dask_executor, warm_workers
    from .scale.robustness import MonteCarloResult, SampleTable, SpecMask, monte_carlo
    from .scale.sweeps import SweepResult, sweep
    from .scale.uncertainty import Distribution, Uncertainty
    from .sensor import Noise, Quantizer, Sensor, quantize, uniform_noise, white_noise
    from .simulation import (
        ConvergenceWarning,
        DivergenceWarning,
        OpenLoopResult,
        SimulationResult,
        simulate,
        simulate_open_loop,
    )
    from .simulation.metrics import (
        CumulativePSD,
        PseudoSensitivity,
        cumulative_psd,
        error_cpsd,
        pseudo_sensitivity,
        quantization_floor_db,
    )
    from .simulation.multitone import MultitoneSensitivity, multitone_sensitivity
    from .simulation.setpoint import SetPoint, SetpointPerformance, point_to_point, scan, setpoint_performance
    from .simulation.steady import SteadyState
    from .timereg import TimeRegularization, TimeRegularizationWarning, df_validity, hold_samples, rho_for

__all__ = [
    "ResetElement", "clegg_integrator", "gfore", "gsore", "pi_ci", "cglp", "cglp2",
    "ResetController", "ControllerRealization", "cglp_pid", "pid", "as_controller", "linear_controller",
    "theta", "sidf", "hosidf", "sidf_frd", "df_validity", "loop_margins", "loop_grid", "open_loop", "LoopMargins",
    "describing_response", "DescribingResponse", "closed_loop_hosidf", "ClosedLoopHOSIDF", "PredictionWarning",
    "Loop", "SampledStability", "TimeRegularization", "TimeRegularizationWarning", "rho_for", "hold_samples",
    "SteadyState", "Sensor", "Quantizer",
    "Noise", "quantize", "white_noise", "uniform_noise", "simulate", "simulate_open_loop", "SimulationResult",
    "OpenLoopResult", "DivergenceWarning", "ConvergenceWarning",
    "pseudo_sensitivity", "PseudoSensitivity", "quantization_floor_db", "error_cpsd", "cumulative_psd",
    "CumulativePSD", "multitone_sensitivity", "MultitoneSensitivity",
    "point_to_point", "scan", "SetPoint", "setpoint_performance", "SetpointPerformance", "sweep", "SweepResult",
    "monte_carlo", "MonteCarloResult", "SampleTable", "SpecMask", "Distribution", "Uncertainty",
    "dask_executor", "warm_workers", "ClusterError", "ResultFileError",
    "hbeta", "theta_n_test", "HBetaResult", "ThetaNResult", "closed_loop_matrix",
    "design_cglp_pid", "DesignResult", "DesignError", "DesignWarning", "tune_time_regularization", "TRTuning",
    "synthesize", "SynthesisResult", "SynthesisWarning",
    "RobustTRChoice",
    "degraded_band", "measured_degraded_band", "DegradedBand",
    "load_frf", "MeasuredResponse", "chirp", "excitation_kind", "frf_estimate", "fit_tf", "FRFEstimate", "TFFit",
    "IdentificationWarning",
    "ControllerStepper", "ControllerState", "export_c", "CExport", "OpCount",
    "ZeroCrossing", "ResetBand", "Hysteresis", "SectorReset", "FixedPoint",
    "FixedPointWarning", "FixedPointOverflowWarning",
    "choose_fixed_point", "WordLengthChoice", "signal_ranges", "SignalRanges", "WordLengthWarning",
]
