"""One argument shape for every analysis of a loop: a ``Loop``, or ``(plant, controller)``.

``Loop(plant, controller, fs)`` and ``design_cglp_pid(plant, ...)`` take the plant first, so the
analyses do too: ``loop_margins``, ``open_loop``, ``loop_grid``, ``hbeta``, ``theta_n_test``,
``closed_loop_matrix`` and ``closed_loop_hosidf`` accept ``(loop, ...)`` or
``(plant, controller, ...)``, the arguments after the loop in the same order either way. The
order of earlier releases, ``(controller, plant)``, is recognised by type (a controller is a
``ResetController`` or ``ResetElement``, a plant never is), still works, and warns with a
``DeprecationWarning``.
"""
from __future__ import annotations

import functools
import inspect
import warnings

from .controller import ResetController
from .elements import ResetElement


def _is_controller(obj):
    return isinstance(obj, (ResetController, ResetElement))


def _is_block(obj):
    """A controller or a linear system object (python-control LTI, clegg LinearBlock): never an
    argument that follows the loop."""
    import control

    from .lti import LinearBlock
    return _is_controller(obj) or isinstance(obj, (control.LTI, LinearBlock))


def loop_analysis(func):
    """Decorate ``func(plant, controller=None, ..., *, loop=None)`` to take a ``Loop`` first.

    The decorated function is called as ``func(loop, ...)``, ``func(plant, controller, ...)`` or
    the deprecated ``func(controller, plant, ...)``; ``func`` always receives
    ``(plant, controller, ...)``, and the ``Loop`` itself as ``loop=`` when it has that keyword
    (hidden from the public signature).
    """
    sig = inspect.signature(func)
    takes_loop = "loop" in sig.parameters
    public = sig.replace(parameters=[p for p in sig.parameters.values() if p.name != "loop"])
    after = public.replace(parameters=[p for p in public.parameters.values()
                                       if p.name not in ("plant", "controller")])
    name = func.__name__

    @functools.wraps(func)
    def analysis(*args, **kwargs):
        from .loop import Loop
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
                shape = str(after)[1:-1]
                raise TypeError(f"{name}: {name}(loop, ...) takes the arguments after the controller, "
                                f"{name}(loop{', ' + shape if shape else ''}): {e}") from None
            bound = public.bind(loop.plant, loop.controller, *rest, **kwargs)
        else:
            old_order = bool(args) and _is_controller(args[0]) and "plant" in kwargs and "controller" not in kwargs
            if old_order:  # f(controller, plant=..., ...) of earlier releases
                args, kwargs = args[1:], {**kwargs, "controller": args[0]}
            try:
                bound = public.bind(*args, **kwargs)
            except TypeError as e:
                raise TypeError(f"{name}: {e}") from None
            plant, controller = bound.arguments.get("plant"), bound.arguments.get("controller")
            if isinstance(controller, Loop):
                raise TypeError(f"{name}: a clegg.Loop goes first, alone: {name}(loop, ...), got "
                                f"{name}({type(plant).__name__}, Loop, ...)")
            if controller is None:
                what = "plant" if _is_controller(plant) else "controller"
                raise TypeError(f"{name}: {what} is required: {name}(plant, controller, ...) or {name}(loop, ...), "
                                f"got only {'a ' if _is_controller(plant) else ''}{type(plant).__name__}")
            if old_order or _is_controller(plant) and not _is_controller(controller):
                warnings.warn(f"{name}(controller, plant) is deprecated: the plant goes first, as in "
                              f"clegg.Loop(plant, controller, fs): {name}(plant, controller, ...) or {name}(loop, ...)",
                              DeprecationWarning, stacklevel=2)
                if not old_order:
                    bound.arguments["plant"], bound.arguments["controller"] = controller, plant
        return func(*bound.args, **bound.kwargs, **({"loop": loop} if takes_loop else {}))

    analysis.__signature__ = public
    return analysis
