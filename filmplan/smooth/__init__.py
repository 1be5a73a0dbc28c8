"""The smoothing stage: grid routes -> flyable piecewise polynomials (issue 4).

Only this subpackage imports osqp (and, later, casadi).
"""

from filmplan.smooth.corridors import safe_boxes
from filmplan.smooth.qp import SmoothResult, SmoothWarm, smooth_route

__all__ = ["SmoothResult", "SmoothWarm", "safe_boxes", "smooth_route"]
