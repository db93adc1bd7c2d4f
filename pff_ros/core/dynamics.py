"""First-order (quasi-static, viscous) part dynamics on a force field (§3).

The part's centroid moves with ``dp/dt = mt * F_P / A`` and it turns about its
centroid with ``dtheta/dt = mr * M_P / J`` (A area, J polar moment about the
centroid).  A viscous drag proportional to contact area gives exactly this form
with ``mt = mr``.  Lifted forces are Lipschitz in the pose even for discontinuous
fields (unit squeeze, unit radial, actuator grids).  Static fields are integrated with a
linearly implicit, L-stable Rosenbrock method (ROS2) with per-member step control: the
stiff approach to a squeeze line or a radial centre is damped in one step instead of
chattering at an explicit method's stability limit.  Time-varying (morph) fields use the
explicit Bogacki-Shampine 3(2) pair.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field as dc_field

import numpy as np

from .fields import Field
from .jsonpath import check_keys, number, require
from .part import Part, wrap_angle

#: Default mobilities: (m/s) per (N/m^2), and (rad/s) per (N m / m^4).
DEFAULT_TRANSLATIONAL_MOBILITY = 0.01
DEFAULT_ROTATIONAL_MOBILITY = 0.01


@dataclass(frozen=True)
class Dynamics:
    """Mobilities of the first-order model (recorded in every strategy).

    Attributes
    ----------
    translational_mobility : float
        mt, centroid speed per lifted force per area, (m/s)/(N/m^2).
    rotational_mobility : float
        mr, angular speed per lifted moment per polar moment, (rad/s)/(N/m^3).
    """

    translational_mobility: float = DEFAULT_TRANSLATIONAL_MOBILITY
    rotational_mobility: float = DEFAULT_ROTATIONAL_MOBILITY

    def __post_init__(self):
        for name in ("translational_mobility", "rotational_mobility"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"dynamics.{name}: must be a positive finite number, got {v!r}")

    def to_json(self):
        return {"translational_mobility": self.translational_mobility,
                "rotational_mobility": self.rotational_mobility}

    @classmethod
    def from_json(cls, obj, path="dynamics"):
        keys = {"translational_mobility", "rotational_mobility"}
        check_keys(obj, keys, path)
        return cls(*(number(require(obj, k, path), f"{path}.{k}", positive=True)
                     for k in ("translational_mobility", "rotational_mobility")))


@dataclass(frozen=True)
class SettleRule:
    """When a part counts as settled: speed below ``speed_tol`` for ``dwell`` seconds.

    Speed is ``max(|dp/dt|, |dtheta/dt| * r_P)``.  ``None`` picks defaults from the
    characteristic time ``tau = r_P / (mt * m)`` (``m`` the field's force scale):
    ``speed_tol = 1e-4 * r_P / tau`` and ``dwell = 2 tau``; a settled part has also been
    slow over at least two accepted steps and is not faster than when it became slow
    (a part creeping away from an unstable equilibrium speeds up).  For static fields the
    linearised distance to the equilibrium, the Newton step ``|J^+ f|`` (pseudo-inverse:
    a squeeze's along-line direction is neutral), must also be below ``distance_tol``
    part radii (positions) and radians (angles): a slow mode then cannot pass for settled.  ``rtol`` is the integrator's local error
    tolerance relative to r_P (positions) and 1 rad (angles).
    """

    speed_tol: float | None = None
    dwell: float | None = None
    rtol: float = 1e-5
    max_time_factor: float = 400.0
    distance_tol: float = 1e-3


@dataclass
class SimulationResult:
    """Outcome of a batch simulation.

    Attributes
    ----------
    final : ndarray (P, 3)
        Final poses ``(x, y, theta)`` (body origin, theta wrapped to [0, 2 pi)).
    settled : ndarray (P,) bool
    settle_times : ndarray (P,)
        Time (s from the start of the run) at which each part met the settle rule (slow
        for a dwell, not speeding up, and linearised distance to equilibrium within
        tolerance); NaN where it never settled.  A part that creeps (an equilibrium
        approached algebraically, not exponentially) is not settled while it creeps.
    end_time : float
        Time the run covered (s).
    trajectories : list of ndarray (T_k, 4)
        ``[t, x, y, theta]`` rows per start (unwrapped theta), when recorded.
    steps : int
        Accepted integrator steps of the slowest member.
    """

    final: np.ndarray
    settled: np.ndarray
    settle_times: np.ndarray
    end_time: float
    trajectories: list = dc_field(default_factory=list)
    steps: int = 0


def characteristic_time(field: Field, part: Part, dynamics: Dynamics) -> float:
    """tau = r_P / (mt * force scale): the time to move one part radius (s)."""
    scale = field.magnitude_scale(part)
    if not scale > 0:
        return math.inf
    return part.mass.radius / (dynamics.translational_mobility * scale)


def velocities(field: Field, part: Part, centroids, thetas, dynamics: Dynamics, s=None):
    """Centroid velocity ``(P, 2)`` (m/s) and angular velocity ``(P,)`` (rad/s)."""
    poses = part.pose_from_centroid(centroids, thetas)
    w = field.lift(part, poses, s)
    v = dynamics.translational_mobility * w.force / part.mass.area
    om = dynamics.rotational_mobility * w.moment / part.mass.polar_moment
    return v, om


ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
_EYE3 = np.eye(3)


def fd_jacobians(rhs, y, t, f0, scale):
    """Finite-difference 3x3 Jacobians ``[member, f_i, y_j]`` of ``rhs`` at ``y`` (one
    batched call over the three probes)."""
    m = len(y)
    eta = 1e-7 * scale
    probe = np.concatenate([y + eta[j] * _EYE3[j] for j in range(3)])
    fp = rhs(probe, np.tile(t, 3)).reshape(3, m, 3)
    return np.transpose((fp - f0[None]) / eta[:, None, None], (1, 2, 0))


def ros2_step(rhs, y, t, h, f0, jac):
    """One ROS2 step (Verwer et al. 1999): linearly implicit, L-stable and of order 2
    for any Jacobian approximation (a W-method).  Returns the new state and the local
    error estimate (difference to the embedded first-order solution)."""
    w = _EYE3[None] - (ROS2_GAMMA * h)[:, None, None] * jac
    k1 = np.linalg.solve(w, f0[..., None])[..., 0]
    f1 = rhs(y + h[:, None] * k1, t + h)
    k2 = np.linalg.solve(w, (f1 - 2.0 * k1)[..., None])[..., 0]
    return y + h[:, None] * (1.5 * k1 + 0.5 * k2), 0.5 * h[:, None] * (k1 + k2)


def simulate(field: Field, part: Part, start_poses, duration=None, dynamics: Dynamics = Dynamics(),
             settle: SettleRule = SettleRule(), record=False, stop_when_settled=None, progress=None):
    """Batch-simulate parts from many start poses under one field.

    Parameters
    ----------
    field : Field
        Time-varying fields (morph) see ``s = t / duration``.
    part : Part
    start_poses : array_like (P, 3)
    duration : float, optional
        Run length (s).  ``None``: run until every part settled, at most
        ``settle.max_time_factor * tau``.
    dynamics : Dynamics
    settle : SettleRule
    record : bool
        Keep every accepted step in ``trajectories``.
    stop_when_settled : bool, optional
        Freeze a part once settled (default: True unless the field is time-varying).
    progress : callable, optional
        ``progress(fraction_done)`` after each accepted batch step.

    Returns
    -------
    SimulationResult
    """
    starts = np.atleast_2d(np.asarray(start_poses, dtype=float))
    if starts.ndim != 2 or starts.shape[1] != 3 or not np.all(np.isfinite(starts)):
        raise ValueError(f"start poses must be finite with shape (P, 3), got {starts.shape}")
    if field.time_varying and duration is None:
        raise ValueError("a time-varying (morph) field needs a step duration")
    if duration is not None and not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be finite and >= 0, got {duration}")
    if stop_when_settled is None:
        stop_when_settled = not field.time_varying
    n = len(starts)
    r = part.mass.radius
    tau = characteristic_time(field, part, dynamics)
    if not math.isfinite(tau):  # a zero field: nothing moves
        tau = 1.0 if duration is None else max(duration, 1e-12)
    speed_tol = settle.speed_tol if settle.speed_tol is not None else 1e-4 * r / tau
    dwell = settle.dwell if settle.dwell is not None else 2.0 * tau
    t_end = duration if duration is not None else settle.max_time_factor * tau
    s_of = (lambda t: t / duration) if (field.time_varying and duration) else (lambda t: None)

    y = np.column_stack([part.centroid_world(starts), starts[:, 2]])
    t = np.zeros(n)
    stiff = not field.time_varying
    h = np.full(n, min(0.01 * tau, t_end if t_end > 0 else 0.01 * tau))
    h_max = max(50.0 * tau if stiff else 0.5 * dwell, 1e-12)
    h_min = 1e-9 * tau
    tol = settle.rtol
    scale = np.array([r, r, 1.0])  # positions count in part radii, angles in radians

    def rhs(yy, tt):
        s = s_of(tt)
        v, om = velocities(field, part, yy[:, :2], yy[:, 2], dynamics,
                           None if s is None else np.asarray(s))
        return np.column_stack([v, om])

    def speed(k):
        return np.maximum(np.hypot(k[:, 0], k[:, 1]), np.abs(k[:, 2]) * r)

    def error_norm(e):
        return np.abs(e / scale).max(axis=1) / tol

    def step_bs23(yi, ti, hi, f0, idx):
        """Bogacki-Shampine 3(2), explicit, first-same-as-last."""
        k2 = rhs(yi + (0.5 * hi)[:, None] * f0, ti + 0.5 * hi)
        k3 = rhs(yi + (0.75 * hi)[:, None] * k2, ti + 0.75 * hi)
        ynew = yi + hi[:, None] * (2.0 / 9.0 * f0 + 1.0 / 3.0 * k2 + 4.0 / 9.0 * k3)
        k4 = rhs(ynew, ti + hi)
        err = hi[:, None] * (-5.0 / 72.0 * f0 + 1.0 / 12.0 * k2 + 1.0 / 9.0 * k3 - 1.0 / 8.0 * k4)
        return ynew, error_norm(err), k4, 3.0


    jacobians = np.zeros((n, 3, 3))
    jac_age = np.full(n, 10**9)

    def refresh_jacobians(idx, yi, ti, f0):
        stale = jac_age[idx] >= 10
        if stale.any():
            k = idx[stale]
            jacobians[k] = fd_jacobians(rhs, yi[stale], ti[stale], f0[stale], scale)
            jac_age[k] = 0

    def step_ros2(yi, ti, hi, f0, idx):
        """ROS2 (Verwer et al. 1999): linearly implicit, L-stable, of order 2 for any
        Jacobian approximation (a W-method), so a finite-difference 3x3 Jacobian per member
        is reused for up to ten accepted steps and refreshed after a rejection.  The
        stiff translation of a part onto a squeeze line decays in one step, so the step
        size follows the slow rotation instead of the fast translation."""
        refresh_jacobians(idx, yi, ti, f0)
        ynew, err = ros2_step(rhs, yi, ti, hi, f0, jacobians[idx])
        return ynew, error_norm(err), None, 2.0

    step = step_ros2 if stiff else step_bs23
    active = np.ones(n, dtype=bool) if t_end > 0 else np.zeros(n, dtype=bool)
    settled = np.zeros(n, dtype=bool)
    below_since = np.full(n, np.nan)
    settled_at = np.full(n, np.nan)
    entry_speed = np.full(n, np.inf)
    low_steps = np.zeros(n, dtype=int)
    k1 = rhs(y, t) if n else np.zeros((0, 3))
    sp0 = speed(k1)
    below_since[sp0 < speed_tol] = 0.0
    entry_speed[sp0 < speed_tol] = sp0[sp0 < speed_tol]
    trajectories = [[np.array([0.0, *starts[i]])] for i in range(n)] if record else []
    steps = 0
    while active.any():
        idx = np.flatnonzero(active)
        hi = np.minimum(h[idx], t_end - t[idx])
        yi, ti, f0 = y[idx], t[idx], k1[idx]
        ynew, err, fnew, order = step(yi, ti, hi, f0, idx)
        finite = np.all(np.isfinite(ynew), axis=1) & np.isfinite(err)
        err = np.where(finite, err, np.inf)
        accept = (err <= 1.0) | ((hi <= h_min) & finite)
        factor = np.clip(0.9 * np.where(err > 0, err, 1e-10) ** (-1.0 / (order + 1.0)), 0.2, 5.0)
        h[idx] = np.clip(hi * factor, h_min, h_max)
        acc = idx[accept]
        jac_age[acc] += 1
        jac_age[idx[~accept]] = 10**9  # a rejected step gets a fresh Jacobian
        if acc.size:
            steps += 1
            y[acc] = ynew[accept]
            t[acc] = ti[accept] + hi[accept]
            k1[acc] = fnew[accept] if fnew is not None else rhs(y[acc], t[acc])
            sp = speed(k1[acc])
            slow = sp < speed_tol
            bs = below_since[acc]
            entering = slow & np.isnan(bs)
            entry_speed[acc] = np.where(entering, sp, np.where(slow, entry_speed[acc], np.inf))
            bs = np.where(slow, np.where(np.isnan(bs), t[acc], bs), np.nan)
            below_since[acc] = bs
            low_steps[acc] = np.where(slow, low_steps[acc] + 1, 0)
            # slow but speeding up means leaving an unstable equilibrium: not settled
            done_settle = slow & (t[acc] - bs >= dwell) & (low_steps[acc] >= 2) & (sp <= entry_speed[acc])
            if stiff and done_settle.any():
                cand = acc[done_settle]
                newton = np.einsum("pij,pj->pi", np.linalg.pinv(jacobians[cand], rcond=1e-9), k1[cand])  # noqa
                near = np.abs(newton / scale).max(axis=1) <= settle.distance_tol
                done_settle[np.flatnonzero(done_settle)[~near]] = False
            newly = done_settle & ~settled[acc]
            settled_at[acc[newly]] = t[acc[newly]]
            settled[acc] = settled[acc] | done_settle
            finished = t[acc] >= t_end - 1e-12 * max(1.0, t_end)
            stop = finished | (done_settle if stop_when_settled else np.zeros_like(finished))
            active[acc[stop]] = False
            if record:
                poses_now = part.pose_from_centroid(y[acc, :2], y[acc, 2])
                for j, i in enumerate(acc):
                    trajectories[i].append(np.array([t[i], *poses_now[j]]))
            if progress is not None:
                progress(float(np.mean(np.where(active, t / t_end if t_end > 0 else 1.0, 1.0))))
    final = part.pose_from_centroid(y[:, :2], y[:, 2]) if n else np.zeros((0, 3))
    # a part still under tolerance at the end of a fixed-duration run counts as settled
    late = ~settled & ~np.isnan(below_since) & (t - below_since >= dwell)
    settled_at[late] = t[late]
    settled |= late
    settle_times = np.where(settled, settled_at, np.nan)
    final = final.copy()
    final[:, 2] = wrap_angle(final[:, 2])
    trajs = [np.vstack(tr) for tr in trajectories] if record else []
    return SimulationResult(final=final, settled=settled, settle_times=settle_times,
                            end_time=float(t.max()) if n else 0.0, trajectories=trajs, steps=steps)


class Stepper:
    """Advances many parts through whatever field is applied, tick by tick (the loop of
    an array driver).  Keeps each part's step size and Jacobian between ticks, so a
    tick costs about one ROS2 step; a new field invalidates the Jacobians.

    Parameters
    ----------
    part : Part
    poses : array_like (P, 3)
    dynamics : Dynamics
    rtol : float
        Local error tolerance (part radii / radians).
    """

    def __init__(self, part: Part, poses, dynamics: Dynamics = Dynamics(), rtol=2e-3):
        self.part, self.dynamics, self.rtol = part, dynamics, rtol
        self.scale = np.array([part.mass.radius, part.mass.radius, 1.0])
        self.set_poses(poses)

    def set_poses(self, poses):
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        self.y = np.column_stack([self.part.centroid_world(poses), poses[:, 2]])
        self.h = np.full(len(poses), np.nan)
        self.jac = None
        self._field = None

    @property
    def poses(self):
        p = self.part.pose_from_centroid(self.y[:, :2], self.y[:, 2])
        p[:, 2] = wrap_angle(p[:, 2])
        return p

    def advance(self, field: Field | None, dt, s=None):
        """Move every part ``dt`` seconds under ``field`` (None: nothing moves)."""
        if field is None or dt <= 0 or not len(self.y):
            return self.poses
        part, dyn = self.part, self.dynamics

        def rhs(yy, tt):
            v, om = velocities(field, part, yy[:, :2], yy[:, 2], dyn, s)
            return np.column_stack([v, om])

        n = len(self.y)
        t = np.zeros(n)
        f0 = rhs(self.y, t)
        if field is not self._field or self.jac is None:
            self.jac = fd_jacobians(rhs, self.y, t, f0, self.scale)
            self._field = field
        tau = characteristic_time(field, part, dyn)
        h = np.where(np.isnan(self.h), min(dt, 0.01 * tau if math.isfinite(tau) else dt), self.h)
        active = np.ones(n, dtype=bool)
        for _ in range(10000):
            idx = np.flatnonzero(active)
            if not idx.size:
                break
            hi = np.minimum(h[idx], dt - t[idx])
            ynew, err = ros2_step(rhs, self.y[idx], t[idx], hi, f0[idx], self.jac[idx])
            norm = np.abs(err / self.scale).max(axis=1) / self.rtol
            norm = np.where(np.all(np.isfinite(ynew), axis=1), norm, np.inf)
            ok = (norm <= 1.0) | (hi <= 1e-9 * dt)
            factor = np.clip(0.9 * np.where(norm > 0, norm, 1e-10) ** (-1.0 / 3.0), 0.2, 5.0)
            h[idx] = np.maximum(hi * factor, 1e-12)
            acc = idx[ok]
            self.y[acc] = ynew[ok]
            t[acc] += hi[ok]
            if acc.size:
                f0[acc] = rhs(self.y[acc], t[acc])
            rej = idx[~ok]
            if rej.size:
                self.jac[rej] = fd_jacobians(rhs, self.y[rej], t[rej], f0[rej], self.scale)
            active[acc[t[acc] >= dt - 1e-12 * dt]] = False
        self.h = h
        return self.poses
