"""Control stage: controllers, prediction models and constraints (SPEC §3)."""

from greenhouse_ros.control.base import Controller, ControlStatus, Measurement
from greenhouse_ros.control.constraints import BoundTightening, InputLimits, OutputBounds
from greenhouse_ros.control.economic_mpc import EconomicMPC, MPCConfig
from greenhouse_ros.control.prediction import History, PredictionModel, VanHentenPrediction
from greenhouse_ros.control.rule_based import RuleBasedController, RuleConfig

__all__ = ['BoundTightening', 'ControlStatus', 'Controller', 'EconomicMPC', 'History',
           'InputLimits', 'MPCConfig', 'Measurement', 'OutputBounds', 'PredictionModel',
           'RuleBasedController', 'RuleConfig', 'VanHentenPrediction']
