"""The plant is not the model: model errors, actuators, sensing (all off by default).

* :mod:`wbc.plant.model_error`: the controller's model differs from the MuJoCo plant (mass
  scale, per-link perturbations, the reference implementation's ``M`` and ``h`` scaling, a
  payload the controller does not know);
* :mod:`wbc.plant.actuation`: armature and joint friction in the plant, the motors' delay,
  bandwidth, rate limit, noise and torque limit;
* :mod:`wbc.plant.sensing`: force/torque delay and low-pass, noise on the state estimate, a
  sense-to-act latency;
* :mod:`wbc.plant.interface`: the two joined for a runner.

MuJoCo's contact parameters are :class:`wbc.robot.SceneOptions`'.
"""

from wbc.plant.actuation import ActuationParameters, Actuators
from wbc.plant.interface import PlantInterface, Reading
from wbc.plant.model_error import LinkPerturbation, ModelError, Payload, ScaledDynamics
from wbc.plant.sensing import EstimationNoise, Sample, SensingParameters, Sensors

__all__ = [
    "ActuationParameters",
    "Actuators",
    "EstimationNoise",
    "LinkPerturbation",
    "ModelError",
    "Payload",
    "PlantInterface",
    "Reading",
    "Sample",
    "ScaledDynamics",
    "SensingParameters",
    "Sensors",
]
