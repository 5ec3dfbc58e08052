"""The layout of the built-in controllers' compiled kernels: slot numbers only.

Each law packs its parameters into a vector ``p`` and keeps its state in a vector
``s``; these constants name the slots (``IMP_`` impedance control (5.2)-(5.4),
``PD_`` compliance control, ``DF_`` direct force control, ``OB_`` the observer
laws (6.8)-(6.10), ``OL_`` observer impedance control with a load-torque state).  They live apart from :mod:`forcekit.control._kernels` so
that building a law does not import Numba: the kernels load on the first step.
"""

from __future__ import annotations

#: The compiled dispatch table of :func:`forcekit.control.kernels.controller_step`:
#: a built-in kernel's ``kind`` is its position here (read by the registry only).
BUILTIN_KERNELS = ("impedance_step", "pd_step", "direct_force_step", "observer_step",
                   "observer_load_step")

# --- impedance control, eqs. (5.2)-(5.4) ---
IMP_KC, IMP_INV_TI, IMP_AW, IMP_K, IMP_D, IMP_UMAX = 0, 1, 2, 3, 4, 5
IMP_VEL_TRUE, IMP_AD, IMP_INV_TF, IMP_AP, IMP_INV_TP, IMP_HAS_PF, IMP_TS = 6, 7, 8, 9, 10, 11, 12
IMP_BD = 13
IMP_NP = 14
IMP_S_INT, IMP_S_XF, IMP_S_EP, IMP_S_RF = 0, 1, 2, 3
IMP_NS = 4

# --- compliance (PD) control ---
PD_KP, PD_KD, PD_UMAX, PD_VEL_TRUE, PD_AD, PD_INV_TF, PD_AP, PD_HAS_PF, PD_BD = 0, 1, 2, 3, 4, 5, 6, 7, 8
PD_NP = 9
PD_S_XF, PD_S_EP, PD_S_RF = 0, 1, 2
PD_NS = 3

# --- direct force control (Fig 2.1) ---
DF_KF, DF_INV_TI, DF_AW, DF_QMIN, DF_QMAX, DF_KP, DF_KD, DF_UMAX = 0, 1, 2, 3, 4, 5, 6, 7
DF_VEL_TRUE, DF_AD, DF_INV_TF, DF_AP, DF_HAS_PF, DF_TS, DF_BD = 8, 9, 10, 11, 12, 13, 14
DF_NP = 15
DF_S_INT, DF_S_XF, DF_S_EP, DF_S_RF, DF_S_Q0, DF_S_QREF = 0, 1, 2, 3, 4, 5
DF_NS = 6

# --- observer-based laws, eqs. (6.8)-(6.10) ---
OB_LAW, OB_C, OB_LR, OB_UMAX, OB_KF, OB_INV_TI, OB_AW, OB_RMIN, OB_RMAX = 0, 1, 2, 3, 4, 5, 6, 7, 8
OB_TSW, OB_ABUMP, OB_TS = 9, 10, 11
OB_L, OB_PHI, OB_GU, OB_GF, OB_KC = 12, 16, 32, 36, 40
OB_NP = 44
OB_LAW_IMPEDANCE, OB_LAW_COMPLIANCE, OB_LAW_FORCE = 0.0, 1.0, 2.0
OB_S_XH, OB_S_INT, OB_S_BUMP, OB_S_R0, OB_S_RPOS, OB_S_ON = 0, 4, 5, 6, 7, 8
OB_S_UP, OB_S_FP, OB_S_STARTED = 9, 10, 11
OB_NS = 12

# --- observer impedance control with a load-torque state (integral action) ---
OL_C, OL_UMAX, OL_NLOAD = 0, 1, 2
OL_L, OL_PHI, OL_GU, OL_GF, OL_KC = 3, 7, 32, 37, 42   # L (4), Phi (5 x 5), Gu, Gf, Kc (5 each)
OL_NP = 47
OL_S_XH, OL_S_LOAD, OL_S_UP, OL_S_FP, OL_S_STARTED = 0, 4, 5, 6, 7   # xhat (4), load estimate
OL_NS = 8
