"""Analytic guidance laws of a Dubins vehicle toward a point, with and without a known wind
(dissertation §5.3.1, §5.4.1), and the minimum time-to-go of the free-final-heading Markov-Dubins
problem (Fig. 5.3).

Conventions (dissertation ch. 5): phi = theta - atan2(y, x) + pi is the heading minus the
line-of-sight
angle, phi > 0 when the target is to the right; gamma = theta - theta_w; the normalised control
u in [-1, 1] turns the heading at u v / rho_min rad/s (u > 0 is a left, counter-clockwise
turn).  Every function is vectorised: array arguments broadcast against each other.

Geometry is done in the *vehicle frame*: vehicle at the origin heading along +x, so the target
is at q = r (cos phi, -sin phi) and a wind of speed v_w blowing toward theta_w has velocity
w = v_w (cos gamma, -sin gamma).  The right (clockwise, u = -1) turning circle has its centre
at (0, -rho_min), the left one at (0, +rho_min); the region C_+ of eq. 5.7 is the inside of the
right circle and C_- (5.6) the inside of the left one.
"""
from __future__ import annotations

import numpy as np

from sdc_guidance.models.geometry import TWO_PI, wrap_to_2pi, wrap_to_pi_inclusive



# ---- still air: GPP and OPP ----------------------------------------------------------------------
def gpp_control(phi: np.ndarray) -> np.ndarray:
    """Geometric pure pursuit, eq. 5.5: turn the heading toward the target.

    Parameters
    ----------
    phi : array_like
        Heading minus line of sight, rad (any range; wrapped to (-pi, pi]).

    Returns
    -------
    ndarray
        u = -1 for phi in (0, pi], 0 for phi = 0, +1 for phi in (-pi, 0).
    """
    phi = wrap_to_pi_inclusive(phi)
    return np.where(phi > 0.0, -1.0, np.where(phi < 0.0, 1.0, 0.0))


def in_c_plus(r: np.ndarray, phi: np.ndarray, min_turn_radius: float = 1.0) -> np.ndarray:
    """Interior of C_+ (eq. 5.7): r < 2 rho_min sin(phi), phi > 0 -- the target is inside the
    right turning circle, unreachable by turning toward it."""
    phi = wrap_to_pi_inclusive(phi)
    return (phi > 0.0) & (np.asarray(r) < 2.0 * min_turn_radius * np.sin(phi))


def in_c_minus(r: np.ndarray, phi: np.ndarray, min_turn_radius: float = 1.0) -> np.ndarray:
    """Interior of C_- (eq. 5.6): r < 2 rho_min sin(-phi), phi < 0."""
    phi = wrap_to_pi_inclusive(phi)
    return (phi < 0.0) & (np.asarray(r) < 2.0 * min_turn_radius * np.sin(-phi))


def opp_control(r: np.ndarray, phi: np.ndarray, min_turn_radius: float = 1.0) -> np.ndarray:
    """Optimal pure pursuit, eq. 5.8: GPP, except u = +1 inside C_+ and u = -1 inside C_-
    (turn away first, so that the turning circle can reach the target)."""
    u = gpp_control(phi)
    u = np.where(in_c_plus(r, phi, min_turn_radius), 1.0, u)
    return np.where(in_c_minus(r, phi, min_turn_radius), -1.0, u)


def opp_switching_curves(min_turn_radius: float = 1.0, n: int = 400) -> dict:
    """The switching curves of OPP in the (r, phi) plane, for plotting over a policy.

    Returns
    -------
    dict of name -> (r, phi) arrays
        ``'S_-'``: boundary of C_+ (r = 2 rho sin phi, 0 < phi < pi), along which u = -1 leads
        into the target; ``'S_+'``: boundary of C_- (its mirror image); ``'S_0'``: phi = 0.
    """
    phi = np.linspace(0.0, np.pi, n)
    r = 2.0 * min_turn_radius * np.sin(phi)
    return {'S_-': (r, phi), 'S_+': (r, -phi), 'S_0': (np.array([0.0, np.inf]), np.zeros(2))}


# ---- still air: minimum time of the Markov-Dubins problem with free final heading ---------------
def _target_in_vehicle_frame(r, phi):
    return r * np.cos(phi), -r * np.sin(phi)


def _rs_length(qx, qy, rho):
    """Right arc then straight line to the point q: length (m), inf where q is inside the right
    circle.  The arc angle alpha makes the heading point along the tangent to q."""
    dx, dy = qx, qy + rho                      # q relative to the right centre (0, -rho)
    tangent_sq = dx * dx + dy * dy - rho * rho
    with np.errstate(invalid='ignore'):
        tangent = np.sqrt(tangent_sq)
        alpha = wrap_to_2pi(np.arctan2(rho, tangent) - np.arctan2(dy, dx))
    # alpha within rounding of a full turn is the straight-ahead case alpha = 0
    alpha = np.where(TWO_PI - alpha < 1e-12, 0.0, alpha)
    length = rho * alpha + tangent
    return np.where(tangent_sq >= 0.0, length, np.inf), alpha


def _lr_length(qx, qy, rho):
    """Left arc then right arc ending on the point q (the C_+ manoeuvre): length (m), inf
    where no such path exists (q not within [rho, 3 rho] of the left centre).

    With beta the left arc, the right centre is C_L + 2 rho (sin beta, -cos beta) and must be at
    distance rho from q, i.e. sin(beta - zeta) = (|D|^2 + 3 rho^2) / (4 rho |D|), D = q - C_L,
    zeta = arg D: two roots; the shorter total path is kept."""
    dx, dy = qx, qy - rho                      # D = q - C_L, C_L = (0, rho)
    dist = np.hypot(dx, dy)
    with np.errstate(invalid='ignore', divide='ignore'):
        s = (dist * dist + 3.0 * rho * rho) / (4.0 * rho * dist)
        feasible = s <= 1.0 + 1e-12
        a = np.arcsin(np.clip(s, -1.0, 1.0))
        zeta = np.arctan2(dy, dx)
        best = np.full(np.shape(dist), np.inf)
        for root in (a, np.pi - a):
            beta = wrap_to_2pi(zeta + root)
            cx = 2.0 * rho * np.sin(beta)          # right centre C_2
            cy = rho - 2.0 * rho * np.cos(beta)
            start = np.arctan2(np.cos(beta), -np.sin(beta))    # arg(P_1 - C_2)
            end = np.arctan2(qy - cy, qx - cx)                 # arg(q - C_2)
            second = wrap_to_2pi(start - end)                # clockwise arc P_1 -> q
            best = np.minimum(best, rho * (beta + second))
    return np.where(feasible, best, np.inf)


def markov_dubins(r: np.ndarray, phi: np.ndarray, speed: float = 1.0,
                  min_turn_radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Minimum time to the point target with free final heading in still air, and the first
    control of an optimal path (dissertation Fig. 5.2, 5.3; Bui et al. / Boissonnat: optimal paths
    are
    CS or CC).

    The time is the minimum over the four families right-straight, left-straight,
    left-right and right-left, each in closed form.

    Parameters
    ----------
    r : array_like
        Distance to the target, m (> 0).
    phi : array_like
        Heading minus line of sight, rad.
    speed, min_turn_radius : float
        v (m/s) and rho_min (m).

    Returns
    -------
    time : ndarray
        T_DV(r, phi), s.
    first_control : ndarray
        u of the first arc of the fastest family: -1 (right), +1 (left), 0 when the target is
        straight ahead.
    """
    r, phi = np.broadcast_arrays(np.asarray(r, dtype=float), wrap_to_pi_inclusive(phi))
    rho = float(min_turn_radius)
    qx, qy = _target_in_vehicle_frame(r, phi)
    rs, alpha_r = _rs_length(qx, qy, rho)
    ls, alpha_l = _rs_length(qx, -qy, rho)     # mirror image: left turn then straight
    lr = _lr_length(qx, qy, rho)
    rl = _lr_length(qx, -qy, rho)
    lengths = np.stack([rs, ls, lr, rl])
    family = np.argmin(lengths, axis=0)
    first = np.array([-1.0, 1.0, 1.0, -1.0])[family]
    straight = ((family == 0) & (alpha_r == 0.0)) | ((family == 1) & (alpha_l == 0.0))
    first = np.where(straight, 0.0, first)
    return np.min(lengths, axis=0) / speed, first


def markov_dubins_time(r, phi, speed: float = 1.0, min_turn_radius: float = 1.0) -> np.ndarray:
    """T_DV(r, phi) of :func:`markov_dubins`, s."""
    return markov_dubins(r, phi, speed, min_turn_radius)[0]


# ---- known constant wind: GPN and OPN -----------------------------------------------------------
def wind_in_vehicle_frame(gamma, wind_speed: float):
    """Wind velocity (m/s) in the vehicle frame: v_w (cos gamma, -sin gamma)."""
    gamma = np.asarray(gamma, dtype=float)
    return wind_speed * np.cos(gamma), -wind_speed * np.sin(gamma)


def inertial_los_angle(phi, gamma, speed: float = 1.0, wind_speed: float = 0.5) -> np.ndarray:
    """psi of eq. 5.13: angle of the inertial velocity minus the line-of-sight angle, rad,
    in (-pi, pi].  psi = phi + atan2(-v_w sin gamma, v + v_w cos gamma)."""
    wx, wy = wind_in_vehicle_frame(gamma, wind_speed)
    return wrap_to_pi_inclusive(np.asarray(phi, dtype=float) + np.arctan2(wy, speed + wx))


def gpn_control(phi, gamma, speed: float = 1.0, wind_speed: float = 0.5) -> np.ndarray:
    """Geometric parallel navigation, eq. 5.12: GPP applied to the inertial velocity."""
    return gpp_control(inertial_los_angle(phi, gamma, speed, wind_speed))


def _image_of_circle_boundary(sign: float, wx, wy, speed: float, rho: float, n: int):
    """The curve H(dC) in the vehicle frame: targets reached by one pure turn in the wind.

    A target at angle a along the turning circle (sign -1: right circle, +1: left) is reached
    in still air by the arc alone in time rho a / v; in the wind that arc ends displaced by
    w rho a / v (eqs. 5.14-5.15 with T_DV = rho a / v on S_+-).  Shape (..., n, 2)."""
    a = np.linspace(0.0, TWO_PI, n)
    t = rho * a / speed
    # still-air point on the circle: right circle C + rho (sin a, cos a) with C = (0, -rho),
    # left circle mirrored in the heading axis
    px = rho * np.sin(a)
    py = sign * rho * (1.0 - np.cos(a))
    wx = np.asarray(wx, dtype=float)[..., None]
    wy = np.asarray(wy, dtype=float)[..., None]
    return np.stack(np.broadcast_arrays(px + wx * t, py + wy * t), axis=-1)


def _winding_inside(px, py, polygon: np.ndarray) -> np.ndarray:
    """Non-zero winding rule: is (px, py) inside the closed polygon?  Vectorised over points,
    each with its own polygon.

    Parameters
    ----------
    px, py : ndarray (m,)
    polygon : ndarray (m, n, 2)
        Vertices; the last vertex connects back to the first.
    """
    x0 = polygon[..., 0] - px[:, None]
    y0 = polygon[..., 1] - py[:, None]
    x1 = np.roll(x0, -1, axis=1)
    y1 = np.roll(y0, -1, axis=1)
    cross = x0 * y1 - x1 * y0
    upward = (y0 <= 0.0) & (y1 > 0.0) & (cross > 0.0)
    downward = (y0 > 0.0) & (y1 <= 0.0) & (cross < 0.0)
    return (upward.sum(axis=1) - downward.sum(axis=1)) != 0


def opn_control(r, phi, gamma, speed: float = 1.0, min_turn_radius: float = 1.0,
                wind_speed: float = 0.5, n_vertices: int = 73) -> np.ndarray:
    """Optimal parallel navigation (dissertation §5.4.1): the time-optimal first control for a known
    constant wind, through the transformation H of eqs. 5.14-5.15.

    H maps a still-air target position q to q + w T_DV(q) (the vehicle frame moves with the
    air, so flying the still-air optimal path in the wind ends displaced by w T).  The OPN
    switching surfaces S_+- are the images of OPP's S_+- (the turning circles), so the regions
    where OPN turns away first are the images H(C_+) and H(C_-): the areas enclosed by the curve
    q(a) + w rho a / v, a in [0, 2 pi], closed by the segment back to the vehicle.  Inside
    H(C_+) u = +1, inside H(C_-) u = -1, elsewhere GPN.

    Parameters
    ----------
    r, phi, gamma : array_like
        State (m, rad, rad), broadcast together.
    n_vertices : int
        Points on each image curve; the chords deviate from the curve by at most about
        (1 + v_w / v) rho (2 pi / n)^2 / 8, 1e-3 m for the default 73.

    Returns
    -------
    ndarray
        u in {-1, 0, +1}.
    """
    r, phi, gamma = np.broadcast_arrays(np.asarray(r, dtype=float), wrap_to_pi_inclusive(phi),
                                        np.asarray(gamma, dtype=float))
    shape = r.shape
    r, phi, gamma = r.ravel(), phi.ravel(), gamma.ravel()
    u = gpn_control(phi, gamma, speed, wind_speed)
    rho = float(min_turn_radius)
    # H(C_+-) lies within 2 rho + 2 pi rho v_w / v of the vehicle: only test states that close
    near = np.flatnonzero(r <= 2.0 * rho * (1.0 + np.pi * wind_speed / speed) + 1e-9)
    if near.size:
        qx, qy = _target_in_vehicle_frame(r[near], phi[near])
        wx, wy = wind_in_vehicle_frame(gamma[near], wind_speed)
        for sign, turn_away in ((-1.0, 1.0), (1.0, -1.0)):   # right circle C_+, left circle C_-
            polygon = _image_of_circle_boundary(sign, wx, wy, speed, rho, n_vertices)
            inside = _winding_inside(qx, qy, polygon)
            u[near[inside]] = turn_away
    return u.reshape(shape)


def opn_switching_curves(gamma: float, speed: float = 1.0, min_turn_radius: float = 1.0,
                         wind_speed: float = 0.5, n: int = 400) -> dict:
    """OPN's switching curves in the (r, phi) plane for a fixed gamma (Fig. 5.6, 5.7).

    Returns
    -------
    dict of name -> (r, phi) arrays
        ``'S_-'`` = H(S_-) (boundary of H(C_+)), ``'S_+'`` = H(S_+), and ``'S_0'``: the
        line psi = 0 where the inertial velocity points at the target.
    """
    wx, wy = wind_in_vehicle_frame(gamma, wind_speed)
    curves = {}
    for name, sign in (('S_-', -1.0), ('S_+', 1.0)):
        xy = _image_of_circle_boundary(sign, wx, wy, speed, min_turn_radius, n)
        qx, qy = xy[..., 0], xy[..., 1]
        curves[name] = (np.hypot(qx, qy), wrap_to_pi_inclusive(-np.arctan2(qy, qx)))
    chi = np.arctan2(wy, speed + wx)              # inertial course relative to the heading
    curves['S_0'] = (np.array([0.0, np.inf]), np.full(2, float(wrap_to_pi_inclusive(-chi))))
    return curves
