"""Self-triggered scheduling core of ch. 7 (ROS-free)."""
from .analytic import (  # noqa: F401
    A_bound,
    B_bound,
    C_bound,
    D_bound,
    TriggerParams,
    cd_rate,
    identity,
    lower_bound_ab,
    lower_bound_cd,
    tau_ab,
    tau_cd,
    tau_periodic,
)
