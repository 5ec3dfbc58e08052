"""The compiled kernels of the control stage, for engines that inline them (Numba).

Importing this module loads Numba.

* ``controller_step(kind, p, s, m)`` steps a built-in law;
  ``kernel_arguments(law)`` gives the ``(kind, user_kernel)`` pair a compiled
  loop passes beside the law's parameters and state: for a built-in law its
  dispatch code and the unused :func:`no_user_kernel`; for a user's registered
  law :data:`~forcekit.control.USER_KIND` and its ``step`` compiled as a Numba
  ``cfunc`` of :data:`KERNEL_SIGNATURE`, which the loop calls through a
  pointer.  The loop branches ``controller_step(kind, p, s, m) if kind >= 0
  else user_kernel(p, s, m)``, so the built-ins keep their inlined, cached path.
* ``put_time``, ``put_joint``, ``put_true_state`` and ``put_wrench`` are the
  compiled twins of the measurement builder in :mod:`forcekit.control` (see
  :class:`forcekit.control.SignalLayout`); ``M_T``, ``M_Q``, ``M_F``, ``M_R``,
  ``M_X`` and ``M_SIZE`` its one-joint slots.
"""

from ._kernels import (
    IMPEDANCE_COLUMNS,
    IMPEDANCE_KIND,
    KERNEL_SIGNATURE,
    controller_step,
    filtered_derivative,
    impedance_columns,
    impedance_pi,
    kernel_arguments,
    no_user_kernel,
    put_joint,
    put_time,
    put_true_state,
    put_wrench,
    user_kernel,
)
from ._measurement import M_F, M_Q, M_R, M_SIZE, M_T, M_X

__all__ = ["controller_step", "impedance_pi", "filtered_derivative", "impedance_columns",
           "IMPEDANCE_COLUMNS", "IMPEDANCE_KIND", "kernel_arguments", "user_kernel", "no_user_kernel", "KERNEL_SIGNATURE",
           "put_time", "put_joint", "put_true_state", "put_wrench",
           "M_T", "M_Q", "M_F", "M_R", "M_X", "M_SIZE"]
