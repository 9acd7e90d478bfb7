"""The scenario: its dataclasses, loading with ``--set`` overrides, and validation.

The lowest layer: it imports nothing else of the package. Every field, its
unit and the paper's symbol is documented in :mod:`grinding.config.scenario`;
``docs/scenario.md`` lists them all, generated from those declarations by
:mod:`grinding.config.reference`.
"""

from grinding.config.loading import (
    DefaultScenarioName,
    LoadScenario,
    ScenarioNames,
    WriteScenario,
)
from grinding.config.passes import RepeatPath
from grinding.config.paths import ModelsDir, ResolveModelPath
from grinding.config.scenario import (
    DEFAULT_SCENARIO_FILE,
    DEFAULT_SCENARIO_NAME,
    DRIVER_DYNAMICS,
    BaselinesConfig,
    CameraSpec,
    ContactThreshold,
    ControlConfig,
    CreepSpeed,
    DriverConfig,
    FilteredSensorNoise,
    ForceTorqueSensorConfig,
    GainsConfig,
    HardwareConfig,
    MarkerConfig,
    PathWaypoints,
    RasterConfig,
    RasterWaypoints,
    RawForceNoiseBand,
    RemovalConfig,
    RemovalUpdatePeriod,
    RobotConfig,
    SafetyConfig,
    Scenario,
    ScenarioError,
    TaskConfig,
    ToolConfig,
    TouchForce,
    TransitionConfig,
    WallConfig,
    WallDeviationConfig,
)
from grinding.config.validation import Ipv4Problem, ValidateScenario

__all__ = [
    "ContactThreshold",
    "CreepSpeed",
    "TouchForce",
    "FilteredSensorNoise",
    "RawForceNoiseBand",
    "BaselinesConfig",
    "CameraSpec",
    "ControlConfig",
    "DEFAULT_SCENARIO_FILE",
    "DEFAULT_SCENARIO_NAME",
    "DefaultScenarioName",
    "DRIVER_DYNAMICS",
    "DriverConfig",
    "ForceTorqueSensorConfig",
    "GainsConfig",
    "HardwareConfig",
    "Ipv4Problem",
    "LoadScenario",
    "MarkerConfig",
    "ModelsDir",
    "PathWaypoints",
    "RasterConfig",
    "RasterWaypoints",
    "RemovalConfig",
    "RemovalUpdatePeriod",
    "ResolveModelPath",
    "RepeatPath",
    "RobotConfig",
    "SafetyConfig",
    "ScenarioNames",
    "Scenario",
    "ScenarioError",
    "TaskConfig",
    "ToolConfig",
    "TransitionConfig",
    "ValidateScenario",
    "WallConfig",
    "WallDeviationConfig",
    "WriteScenario",
]
