"""Several joints on a physics engine: the thesis' impedance control in 2-D on MuJoCo.

:class:`PlanarArm` is a two-link arm in a vertical plane meeting a
spring-mounted screen (eq. (5.1) in meters); :class:`TaskSpaceImpedance` is the
impedance law (5.2) over vectors, from measured joint angles only;
:func:`simulate_arm` runs the sampled loop on MuJoCo.  The law has the contract of
every law (``Ts``, ``initial_state``, ``step`` over a two-joint
:class:`~forcekit.control.Measurement`), so it also runs under
:func:`~forcekit.runtime.run_loop`, against :class:`SimulatedArm` (the arm as a
backend: its angles and the tip's wrench) or any two-joint backend.
"""

from ._arm import PlanarArm
from ._backend import ARM_LAYOUT, SimulatedArm
from ._control import TaskSpaceImpedance
from ._simulate import ArmResult, simulate_arm

__all__ = ["PlanarArm", "TaskSpaceImpedance", "ArmResult", "simulate_arm", "SimulatedArm", "ARM_LAYOUT"]

# --- task-space laws: trajectories, the joint observer, the laws ---
from ._trajectory import Approach, Circle, Hold, Sequence, TaskTrajectory
from ._observer import JointObserver, model_acceleration
from ._task_law import TaskLaw, quaternion_error
from ._impedance import CartesianImpedance
from ._force_laws import DirectForce, HybridForcePosition, ParallelForcePosition
from ._admittance import Admittance

__all__ += ["TaskTrajectory", "Hold", "Circle", "Approach", "Sequence", "JointObserver",
            "model_acceleration", "TaskLaw", "quaternion_error", "CartesianImpedance", "DirectForce",
            "HybridForcePosition", "ParallelForcePosition", "Admittance"]
