"""Several joints on a physics engine: the thesis' impedance control in 2-D on MuJoCo.

:class:`PlanarArm` is a two-link arm in a vertical plane meeting a
spring-mounted screen (eq. (5.1) in meters); :class:`TaskSpaceImpedance` is the
impedance law (5.2) over vectors, from measured joint angles only;
:func:`simulate_arm` runs the sampled loop on MuJoCo.
"""

from ._arm import PlanarArm
from ._control import TaskSpaceImpedance
from ._simulate import ArmResult, simulate_arm

__all__ = ["PlanarArm", "TaskSpaceImpedance", "ArmResult", "simulate_arm"]
