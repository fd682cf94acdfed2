"""One argument shape for every analysis of a loop: ``(plant, controller, ...)`` or ``(loop, ...)``.

``Loop(plant, controller, fs)`` and ``design_cglp_pid(plant, ...)`` take the plant first, so the
analyses do too: ``loop_margins``, ``open_loop``, ``loop_grid``, ``hbeta``, ``theta_n_test``,
``closed_loop_matrix`` and ``closed_loop_hosidf`` take ``(plant, controller, ...)``, both
required, or a ``clegg.Loop`` in place of the two, ``(loop, ...)``; the arguments after the
controller are the same either way.
"""
from __future__ import annotations

import functools
import inspect

from ..controller import ResetController
from ..elements import ResetElement
from ..reset_law import require_zero_crossing


def _is_block(obj):
    """A controller or a linear system object (python-control LTI, FRD included, clegg LinearBlock,
    measured plant data): never an argument that follows the loop."""
    import control

    from ..lti import LinearBlock, MeasuredResponse, ModelResponse
    return isinstance(obj, (ResetController, ResetElement, control.LTI, LinearBlock, MeasuredResponse,
                            ModelResponse))


def loop_analysis(func=None, *, any_reset_law=False):
    """Decorate ``func(plant, controller, ..., *, loop=None)`` to take a ``Loop`` in place of the two.

    A ``Loop`` whose ``reset_law`` is not the zero crossing is refused (``ValueError`` naming the
    law): the describing-function and stability analyses assume the zero-crossing law. A ``Loop``
    with ``arithmetic`` (a fixed-point controller) is refused by every analysis (``ValueError``
    naming ``arithmetic``): they are analyses of the ideal controller, which
    ``loop.with_(arithmetic=None)`` states explicitly. An analysis
    that does not depend on the law (the base-linear loop) is decorated with ``any_reset_law=True``.

    The public signature is ``func``'s without ``loop``: ``plant`` and ``controller`` are
    required. The decorated function is called as ``func(plant, controller, ...)`` or
    ``func(loop, ...)`` (the arguments after the controller the same); ``func`` always receives
    ``(plant, controller, ...)``, and the ``Loop`` itself as ``loop=`` when it has that keyword.
    """
    if func is None:
        return functools.partial(loop_analysis, any_reset_law=any_reset_law)
    sig = inspect.signature(func)
    takes_loop = "loop" in sig.parameters
    public = sig.replace(parameters=[p for p in sig.parameters.values() if p.name != "loop"])
    after = public.replace(parameters=[p for p in public.parameters.values()
                                       if p.name not in ("plant", "controller")])
    name = func.__name__
    shape = str(after)[1:-1]
    usage = f"{name}{public} or {name}(loop{', ' + shape if shape else ''})"

    @functools.wraps(func)
    def analysis(*args, **kwargs):
        from ..loop import Loop
        if "loop" in kwargs:
            raise TypeError(f"{name}: pass the loop first, {name}(loop, ...), not as loop=")
        loop = None
        if args and isinstance(args[0], Loop):
            loop, rest = args[0], args[1:]
            block = bool(rest) and _is_block(rest[0])
            if block or "plant" in kwargs or "controller" in kwargs:
                raise TypeError(f"{name}: plant and controller must not be given with a clegg.Loop (the loop has "
                                f"its own), got {type(rest[0]).__name__ if block else 'a keyword'} beside it")
            try:
                after.bind(*rest, **kwargs)
            except TypeError as e:
                raise TypeError(f"{name}: {name}(loop, ...) takes the arguments after the controller, "
                                f"{name}(loop{', ' + shape if shape else ''}): {e}") from None
            if not any_reset_law:
                require_zero_crossing(loop.reset_law, name)
            if getattr(loop, "arithmetic", None) is not None:
                raise ValueError(f"arithmetic: {name} analyses the ideal (double-precision) controller and does not "
                                 f"model the loop's {loop.arithmetic}; call {name}(loop.with_(arithmetic=None), ...) "
                                 "for the ideal controller's result, or simulate the fixed-point loop")
            bound = public.bind(loop.plant, loop.controller, *rest, **kwargs)
        else:
            try:
                bound = public.bind(*args, **kwargs)
            except TypeError as e:
                raise TypeError(f"{name}: {e}: {usage}") from None
            if isinstance(bound.arguments["controller"], Loop):
                raise TypeError(f"{name}: a clegg.Loop goes first, alone: {name}(loop, ...), got "
                                f"{name}({type(bound.arguments['plant']).__name__}, Loop, ...)")
        return func(*bound.args, **bound.kwargs, **({"loop": loop} if takes_loop else {}))

    analysis.__signature__ = public
    return analysis
