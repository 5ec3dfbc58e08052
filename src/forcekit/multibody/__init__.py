"""Several joints on a physics engine: the thesis' impedance control in 2-D and 3-D on MuJoCo.

:class:`PlanarArm` is a two-link arm in a vertical plane meeting a
spring-mounted screen (eq. (5.1) in meters); :class:`TaskSpaceImpedance` is the
impedance law (5.2) over vectors, from measured joint angles only;
:func:`simulate_arm` runs the sampled loop on MuJoCo.  The law has the contract of
every law (``Ts``, ``initial_state``, ``step`` over a two-joint
:class:`~forcekit.control.Measurement`), so it also runs under
:func:`~forcekit.runtime.run_loop`, against :class:`SimulatedArm` (the arm as a
backend: its angles and the tip's wrench) or any two-joint backend.

Whole arms: :class:`Arm` loads any MJCF or URDF description and adds what forcekit
needs (motors, a tool site, a six-axis F/T sensor); :func:`irb2000_arm` is the
shipped three-joint arm with a pen facing a :class:`Whiteboard` (rigid or with the
two-mass flexible joints of (4.7)); :class:`ArmKinematics` is a law's own model
copy; :class:`MujocoArm` the arm as a runtime backend; :func:`simulate_task` the
sampled loop of a task-space law.
"""

from ._arm import PlanarArm
from ._backend import ARM_LAYOUT, SimulatedArm
from ._control import TaskSpaceImpedance
from ._simulate import ArmResult, simulate_arm

# --- arms from description files ---------------------------------------------------------
from ._description import Arm
from ._dls import damped_pinv
from ._irb2000 import irb2000_arm
from ._kinematics import ArmKinematics
from ._mujoco_arm import MujocoArm
from ._render import render_png
from ._task_simulate import TaskResult, simulate_task
from ._whiteboard import Whiteboard

__all__ = ["PlanarArm", "TaskSpaceImpedance", "ArmResult", "simulate_arm", "SimulatedArm", "ARM_LAYOUT",
           # arms from description files
           "Arm", "Whiteboard", "irb2000_arm", "ArmKinematics", "damped_pinv", "MujocoArm",
           "TaskResult", "simulate_task", "render_png"]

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
