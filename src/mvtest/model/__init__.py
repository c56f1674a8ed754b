"""mvtest.model — the wheel-assembly physics (Zhang, Aglietti & Zhou, Sec. II; Eqs. 21–26).

Pure computation: no file output, no plotting. SI units inside; rpm only in names
(``speeds_rpm``). DOF orders: grounded (x_w, y_w, z_w, θ_w, φ_w); coupled adds
(x_c, y_c, z_c, θ_c, φ_c). Complex amplitudes A mean the signal Re(A·e^{iΩt}).
"""

from mvtest.model.accel import RigidSeismicRig, accelerometer_prediction
from mvtest.model.fit import FitResult, fit_parameters, load_measured, measured_from_dict
from mvtest.model.matrices import (
    COUPLED_DOF,
    GROUNDED_DOF,
    SystemMatrices,
    coupled_matrices,
    grounded_matrices,
    system_matrices,
)
from mvtest.model.modes import (
    MODE_NAMES,
    CampbellResult,
    CriticalSpeed,
    campbell,
    critical_speeds,
    standstill_frequencies,
)
from mvtest.model.params import (
    SeismicMass,
    WheelParams,
    load_wheel_config,
    plausibility_warnings,
    wheel_config_toml,
    wheel_params_from_dict,
)
from mvtest.model.response import (
    AxisPeak,
    ImbalanceResponse,
    damped_critical_speeds,
    harmonic_response,
    imbalance_response,
)
from mvtest.model.summary import model_summary
from mvtest.model.transient import TransientResponse, sweep_response

__all__ = [
    "MODE_NAMES",
    "RigidSeismicRig",
    "accelerometer_prediction",
    "AxisPeak",
    "CampbellResult",
    "damped_critical_speeds",
    "CriticalSpeed",
    "FitResult",
    "campbell",
    "critical_speeds",
    "fit_parameters",
    "load_measured",
    "measured_from_dict",
    "standstill_frequencies",
    "COUPLED_DOF",
    "GROUNDED_DOF",
    "ImbalanceResponse",
    "SeismicMass",
    "SystemMatrices",
    "WheelParams",
    "coupled_matrices",
    "grounded_matrices",
    "harmonic_response",
    "imbalance_response",
    "model_summary",
    "load_wheel_config",
    "plausibility_warnings",
    "system_matrices",
    "wheel_config_toml",
    "wheel_params_from_dict",
    "TransientResponse",
    "sweep_response",
]
