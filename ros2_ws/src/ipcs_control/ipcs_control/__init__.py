"""The hybrid controller of the paper as a pure library (no ROS imports).

Examples
--------
::

    from ipcs_control import HybridController
    controller = HybridController(load_rig_params(), config=None, strategy="hybrid")
    forces = controller.step(t, state8, (x_d, y_d))      # N, per axis
    controller.last                                       # StepRecord: laws, compensation, timing
"""

from .design import DEFAULT_CONFIG, ControllerConfigError, controller_config, design_hinf
from .hybrid_controller import HybridController, Law, StepRecord
from .strategies import STRATEGIES, TABLE_VI, Strategy, get_strategy

__all__ = ["DEFAULT_CONFIG", "STRATEGIES", "TABLE_VI", "ControllerConfigError", "HybridController", "Law",
           "StepRecord", "Strategy", "controller_config", "design_hinf", "get_strategy"]
