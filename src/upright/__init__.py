"""upright: agile standing-up of torque-controlled humanoids with the 3D DCM (Zambella et al., RA-L 2023).

Pinocchio is the control model, MuJoCo the physics, PAL Talos the reference robot.
"""

import os as _os

# Offscreen rendering needs its OpenGL backend chosen before MuJoCo is first imported; EGL works headless.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
