"""The compiled kernels of the control stage, for engines that inline them (Numba).

Importing this module loads Numba.  ``controller_step(kind, p, s, m)`` steps a
built-in law; ``put_time``, ``put_joint``, ``put_true_state`` and ``put_wrench``
are the compiled twins of the measurement builder in
:mod:`forcekit.control` (see :class:`forcekit.control.SignalLayout`).
"""

from ._kernels import controller_step, put_joint, put_time, put_true_state, put_wrench

__all__ = ["controller_step", "put_time", "put_joint", "put_true_state", "put_wrench"]
