"""Plant stage: the van Henten lettuce greenhouse (SPEC §1)."""

from greenhouse_ros.plant.integrate import rk4, STEP_S
from greenhouse_ros.plant.names import (DISTURBANCE_NAMES, INPUT_NAMES, OUTPUT_NAMES,
                                        STATE_NAMES)
from greenhouse_ros.plant.params import VanHentenParams
from greenhouse_ros.plant.plant import casadi_step, PlantInputError, StepReport, VanHentenPlant, X0

__all__ = ['DISTURBANCE_NAMES', 'INPUT_NAMES', 'OUTPUT_NAMES', 'PlantInputError', 'STATE_NAMES',
           'STEP_S', 'StepReport', 'VanHentenParams', 'VanHentenPlant', 'X0', 'casadi_step', 'rk4']
