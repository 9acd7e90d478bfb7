"""The scenario: its dataclasses, loading with ``--set`` overrides, and validation.

The lowest layer: it imports nothing else of the package. Every field, its
unit and the paper's symbol is documented in :mod:`grinding.config.scenario`.
"""

from grinding.config.loading import LoadScenario
from grinding.config.paths import ModelsDir, ResolveModelPath
from grinding.config.scenario import (
    DEFAULT_SCENARIO_FILE,
    DEFAULT_SCENARIO_NAME,
    DRIVER_DYNAMICS,
    BaselinesConfig,
    CameraSpec,
    ControlConfig,
    DriverConfig,
    ForceTorqueSensorConfig,
    GainsConfig,
    HardwareConfig,
    MarkerConfig,
    RobotConfig,
    SafetyConfig,
    Scenario,
    ScenarioError,
    TaskConfig,
    ToolConfig,
    TransitionConfig,
    WallConfig,
)
from grinding.config.validation import ValidateScenario

__all__ = [
    "BaselinesConfig",
    "CameraSpec",
    "ControlConfig",
    "DEFAULT_SCENARIO_FILE",
    "DEFAULT_SCENARIO_NAME",
    "DRIVER_DYNAMICS",
    "DriverConfig",
    "ForceTorqueSensorConfig",
    "GainsConfig",
    "HardwareConfig",
    "LoadScenario",
    "MarkerConfig",
    "ModelsDir",
    "ResolveModelPath",
    "RobotConfig",
    "SafetyConfig",
    "Scenario",
    "ScenarioError",
    "TaskConfig",
    "ToolConfig",
    "TransitionConfig",
    "ValidateScenario",
    "WallConfig",
]
