"""From a simulated loop to its controller on a target: the per-sample stepper
(``ControllerStepper``) and C99 code generation (``export_c``), both following the kernel's
order-of-evaluation contract (``clegg.simulation.step``)."""
from .c99 import PRECISIONS, CExport, OpCount, export_c, render
from .stepper import ControllerState, ControllerStepper

__all__ = ["ControllerStepper", "ControllerState", "export_c", "render", "CExport", "OpCount", "PRECISIONS"]
