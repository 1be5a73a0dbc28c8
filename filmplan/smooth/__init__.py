"""The smoothing stage: grid routes -> flyable piecewise polynomials.

Only this subpackage imports osqp and casadi.
"""

from filmplan.smooth.corridors import safe_boxes
from filmplan.smooth.offline import SmoothResult, smooth_route
from filmplan.smooth.retime import retime
from filmplan.smooth.stage import (
    CERT_DT,
    Aims,
    Flight,
    FlightStage,
    Window,
    dynamics_ok,
    hover,
)
from filmplan.smooth.track import (
    FlightBounds,
    TrackingResult,
    TrackingWorkspace,
    track_reference,
)

__all__ = [
    "CERT_DT",
    "Aims",
    "Flight",
    "FlightBounds",
    "FlightStage",
    "SmoothResult",
    "TrackingResult",
    "TrackingWorkspace",
    "Window",
    "dynamics_ok",
    "hover",
    "retime",
    "safe_boxes",
    "smooth_route",
    "track_reference",
]
