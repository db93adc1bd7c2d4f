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
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from ..fields.fields import Field
from ..formats.jsonpath import check_keys, number, require
from ..geometry.part import Part, wrap_angle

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
        return {
            "translational_mobility": self.translational_mobility,
            "rotational_mobility": self.rotational_mobility,
        }

    @classmethod
    def from_json(cls, obj, path="dynamics"):
        keys = {"translational_mobility", "rotational_mobility"}
        check_keys(obj, keys, path)
        return cls(
            *(
                number(require(obj, k, path), f"{path}.{k}", positive=True)
                for k in ("translational_mobility", "rotational_mobility")
            )
        )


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
    part radii (positions) and radians (angles): a slow mode then cannot pass for settled.
    ``rtol`` is the integrator's local error tolerance relative to r_P (positions) and
    1 rad (angles).
    """

    speed_tol: float | None = None
    dwell: float | None = None
    rtol: float = 1e-5
    max_time_factor: float = 400.0
    distance_tol: float = 1e-3


#: Tight tolerances for unit-level checks of the dynamics.
DEFAULT_SETTLE = SettleRule()
#: What planners, verification and the grammar tables use: loose enough to be fast, and
#: up to 10,000 characteristic times for parts that converge algebraically.
PLANNING_SETTLE = SettleRule(rtol=2e-3, max_time_factor=10000.0)
#: Monte Carlo, sorting searches and pictures: slightly looser still.
ANALYSIS_SETTLE = SettleRule(rtol=3e-3, max_time_factor=10000.0)
#: Local error tolerance of the array's streaming stepper (part radii / radians).
STREAMING_RTOL = 5e-3
#: Integrator iterations (accepted or rejected batch steps) before a run gives up.
MAX_ITERATIONS = 1_000_000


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
        Batch iterations in which at least one member accepted a step.
    capped : bool
        True when the run stopped at the iteration cap (``MAX_ITERATIONS``) before every
        member reached its end time: the poses are then where the parts had got to.
    arrival_times : ndarray (P,) or None
        With ``arrival_band``: time (s) from which each part stays within the band of its
        final pose (0 for a part that starts inside it).
    lost : ndarray (P,) of bool or None
        Contact runs: the part's centroid left the active area (``boundary: open``).
    max_overlap, max_overlap_m2 : float or None
        Contact runs that measure it: the largest pairwise overlap so far in the run,
        over the smaller part's area and in m^2 (None: not measured).
    """

    final: np.ndarray
    settled: np.ndarray
    settle_times: np.ndarray
    end_time: float
    trajectories: list = dc_field(default_factory=list)
    steps: int = 0
    capped: bool = False
    arrival_times: np.ndarray | None = None
    lost: np.ndarray | None = None
    max_overlap: float | None = None
    max_overlap_m2: float | None = None

    @classmethod
    def joined(cls, pieces):
        """One result of a free-part batch split into consecutive ``pieces`` (their
        starts in order): the per-start arrays joined, the run's end the latest, capped
        if any piece was, and ``steps`` the most of any piece (a lower bound on the
        whole batch's iterations with an accepted step)."""
        arrivals = [p.arrival_times for p in pieces]
        return cls(
            final=np.concatenate([p.final for p in pieces]),
            settled=np.concatenate([p.settled for p in pieces]),
            settle_times=np.concatenate([p.settle_times for p in pieces]),
            end_time=max(p.end_time for p in pieces),
            trajectories=[tr for p in pieces for tr in p.trajectories],
            steps=max(p.steps for p in pieces),
            capped=any(p.capped for p in pieces),
            arrival_times=None if arrivals[0] is None else np.concatenate(arrivals),
        )


#: Fewest starts a batch is split over worker processes for: a batch's cost per
#: integration step barely shrinks below it (a 50-vertex star under R + delta G: 150
#: starts 0.29 s, 75 starts 0.20 s, 40 starts 0.16 s).
SPLIT_MIN_STARTS = 128


@dataclass(frozen=True)
class Workers:
    """Worker processes a batch of independent free-part starts may be split over: a
    ``concurrent.futures`` executor (a process pool) and how many processes it runs.

    Every start is integrated on its own (its own step sizes, Jacobians and settle
    rule), and the lifts compute each pose's wrench from that pose alone, element by
    element (no BLAS product across poses: its kernels round a row by its place in the
    array), so a batch split into consecutive pieces gives bit for bit the results of
    one batch (``test_split_batches``).  Contact runs are not split: a contact world's
    tick follows its fastest part.
    """

    executor: object
    count: int

    def runs(self, n):
        """Consecutive ``(lo, hi)`` runs of ``n`` starts, one per process; one run below
        ``SPLIT_MIN_STARTS`` starts or with one process."""
        k = self.count if n >= SPLIT_MIN_STARTS and self.count > 1 else 1
        edges = np.linspace(0, n, k + 1).astype(int)
        return list(zip(edges[:-1].tolist(), edges[1:].tolist()))

    def map_runs(self, fn, starts, args, progress=None):
        """``fn(starts[lo:hi], *args)`` for each run, in order, on the executor; with
        ``progress``, ``progress(share of runs done)`` as each one comes back."""
        runs = self.runs(len(starts))
        futures = [self.executor.submit(fn, starts[lo:hi], *args) for lo, hi in runs]
        out = []
        for i, fut in enumerate(futures):
            out.append(fut.result())
            if progress is not None:
                progress((i + 1) / len(futures))
        return out


def split_over(workers, n):
    """Whether ``workers`` (a :class:`Workers` or None) split a batch of ``n`` starts."""
    return workers is not None and len(workers.runs(n)) > 1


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


class FieldRHS:
    """Right-hand side ``dy/dt`` of the first-order model for rows ``y = [cx, cy, theta]``
    (centroid and orientation) on one field.

    Parameters
    ----------
    field : Field
    part : Part
    dynamics : Dynamics
    s : float, optional
        Fixed step fraction of a time-varying field (a streamed morph).
    duration : float, optional
        With a time-varying field and no ``s``: the field sees ``s = t / duration``.
    """

    def __init__(self, field: Field, part: Part, dynamics: Dynamics, s=None, duration=None):
        self.field, self.part, self.dynamics = field, part, dynamics
        self.s, self.duration = s, duration

    def __call__(self, y, t):
        s = self.s
        if s is None and self.field.time_varying and self.duration:
            s = np.asarray(t / self.duration)
        v, om = velocities(self.field, self.part, y[:, :2], y[:, 2], self.dynamics, s)
        return np.column_stack([v, om])


ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
_EYE3 = np.eye(3)
_STALE = 10**9


def fd_jacobians(rhs, y, t, f0, scale):
    """Finite-difference 3x3 Jacobians ``[member, f_i, y_j]`` of ``rhs`` at ``y`` (one
    batched call over the three probes)."""
    m = len(y)
    eta = 1e-7 * scale
    probe = np.concatenate([y + eta[j] * _EYE3[j] for j in range(3)])
    fp = rhs(probe, np.tile(t, 3)).reshape(3, m, 3)
    return np.transpose((fp - f0[None]) / eta[:, None, None], (1, 2, 0))


class Rosenbrock2:
    """ROS2 (Verwer et al. 1999): linearly implicit, L-stable and of order 2 for any
    Jacobian approximation (a W-method).  A finite-difference 3x3 Jacobian per member is
    reused for up to ``reuse`` accepted steps and refreshed after a rejection.  The stiff
    translation of a part onto a squeeze line decays in one step, so the step size
    follows the slow rotation instead of the fast translation.

    Implements only a step; :func:`drive` controls the step size.
    """

    order = 2
    stiff = True

    def __init__(self, n, scale, reuse=10):
        self.scale = scale
        self.reuse = reuse
        self.jacobians = np.zeros((n, 3, 3))
        self.age = np.full(n, _STALE)

    def invalidate(self):
        """The field changed: every Jacobian is refreshed at the next step."""
        self.age[:] = _STALE

    def step(self, rhs, idx, y, t, h, f0):
        """One step of members ``idx`` from ``(y, t)`` with sizes ``h``; returns the new
        states, the local error estimate and ``None`` (no derivative at the new state)."""
        stale = self.age[idx] >= self.reuse
        if stale.any():
            k = idx[stale]
            self.jacobians[k] = fd_jacobians(rhs, y[stale], t[stale], f0[stale], self.scale)
            self.age[k] = 0
        jac = self.jacobians[idx]
        w = _EYE3[None] - (ROS2_GAMMA * h)[:, None, None] * jac
        k1 = np.linalg.solve(w, f0[..., None])[..., 0]
        f1 = rhs(y + h[:, None] * k1, t + h)
        k2 = np.linalg.solve(w, (f1 - 2.0 * k1)[..., None])[..., 0]
        return y + h[:, None] * (1.5 * k1 + 0.5 * k2), 0.5 * h[:, None] * (k1 + k2), None

    def record(self, accepted, rejected):
        self.age[accepted] += 1
        self.age[rejected] = _STALE  # a rejected step gets a fresh Jacobian

    def newton_steps(self, idx, f):
        """Linearised distance ``J^+ f`` to the equilibrium of members ``idx``."""
        return np.einsum("pij,pj->pi", np.linalg.pinv(self.jacobians[idx], rcond=1e-9), f)


class BogackiShampine:
    """Bogacki-Shampine 3(2): explicit, first-same-as-last; for time-varying fields."""

    order = 3
    stiff = False

    def invalidate(self):
        pass

    def step(self, rhs, idx, y, t, h, f0):
        k2 = rhs(y + (0.5 * h)[:, None] * f0, t + 0.5 * h)
        k3 = rhs(y + (0.75 * h)[:, None] * k2, t + 0.75 * h)
        ynew = y + h[:, None] * (2.0 / 9.0 * f0 + 1.0 / 3.0 * k2 + 4.0 / 9.0 * k3)
        k4 = rhs(ynew, t + h)
        err = h[:, None] * (-5.0 / 72.0 * f0 + 1.0 / 12.0 * k2 + 1.0 / 9.0 * k3 - 1.0 / 8.0 * k4)
        return ynew, err, k4

    def record(self, accepted, rejected):
        pass

    def newton_steps(self, idx, f):
        return None


class SettleTracker:
    """The settle rule of :class:`SettleRule`, member by member, fed with every accepted
    step: slow for a dwell, slow over at least two steps, not speeding up, and (for a
    stiff stepper) a small Newton distance to the equilibrium."""

    def __init__(self, f0, radius, speed_tol, dwell, distance_tol, scale):
        n = len(f0)
        self.radius, self.speed_tol, self.dwell = radius, speed_tol, dwell
        self.distance_tol, self.scale = distance_tol, scale
        self.settled = np.zeros(n, dtype=bool)
        self.settled_at = np.full(n, np.nan)
        self.below_since = np.full(n, np.nan)
        self.entry_speed = np.full(n, np.inf)
        self.low_steps = np.zeros(n, dtype=int)
        sp0 = self.speed(f0)
        slow0 = sp0 < speed_tol
        self.below_since[slow0] = 0.0
        self.entry_speed[slow0] = sp0[slow0]

    def speed(self, f):
        return np.maximum(np.hypot(f[:, 0], f[:, 1]), np.abs(f[:, 2]) * self.radius)

    def update(self, acc, t, f, stepper):
        """Members ``acc`` accepted a step to times ``t`` with derivatives ``f``; returns
        which of them meet the rule now."""
        sp = self.speed(f)
        slow = sp < self.speed_tol
        bs = self.below_since[acc]
        entering = slow & np.isnan(bs)
        self.entry_speed[acc] = np.where(
            entering, sp, np.where(slow, self.entry_speed[acc], np.inf)
        )
        bs = np.where(slow, np.where(np.isnan(bs), t, bs), np.nan)
        self.below_since[acc] = bs
        self.low_steps[acc] = np.where(slow, self.low_steps[acc] + 1, 0)
        # slow but speeding up means leaving an unstable equilibrium: not settled
        done = (
            slow
            & (t - bs >= self.dwell)
            & (self.low_steps[acc] >= 2)
            & (sp <= self.entry_speed[acc])
        )
        if stepper.stiff and done.any():
            sel = np.flatnonzero(done)
            newton = stepper.newton_steps(acc[sel], f[sel])
            near = np.abs(newton / self.scale).max(axis=1) <= self.distance_tol
            done[sel[~near]] = False
        newly = done & ~self.settled[acc]
        self.settled_at[acc[newly]] = t[newly]
        self.settled[acc] |= done
        return done

    def finish(self, t):
        """Settled flags and settle times at the end of the run; a part still slow for a
        dwell when a fixed-duration run ends counts as settled then."""
        late = ~self.settled & ~np.isnan(self.below_since) & (t - self.below_since >= self.dwell)
        self.settled_at[late] = t[late]
        settled = self.settled | late
        return settled, np.where(settled, self.settled_at, np.nan)


@dataclass
class DriveStats:
    """What one :func:`drive` call did: batch iterations, iterations with an accepted
    step, and whether it stopped at the iteration cap."""

    iterations: int = 0
    steps: int = 0
    capped: bool = False


#: Longest stride of one integration step of :func:`simulate`, in part radii (positions)
#: and radians (angles), at the velocity the step starts with.
MAX_MOVE = 0.25


def drive(
    stepper,
    rhs,
    y,
    t,
    f,
    h,
    t_end,
    active,
    *,
    tol,
    scale,
    h_min,
    h_max,
    on_accept=None,
    max_iterations=MAX_ITERATIONS,
    max_move=None,
) -> DriveStats:
    """The one adaptive step-size loop: advance the ``active`` members of ``y`` (rows
    ``[cx, cy, theta]``, updated in place with ``t``, ``f = rhs(y, t)`` and ``h``) until
    each reaches ``t_end`` or ``on_accept(acc)`` returns True for it.

    The error norm is the largest component of ``|err / scale|`` over ``tol``; a step is
    accepted below 1 or at the minimum step; the new size is ``0.9 norm^(-1/(order+1))``
    times the old, clipped to [0.2, 5] and to [h_min, h_max].  ``max_move`` (in
    ``scale`` units) also bounds each step by the distance the current velocity ``f``
    would cover: the fields are discontinuous (a squeeze line, pixel edges), and a step
    that carries a part across one in a single stride can meet the error test by luck
    and turn the part the wrong way (3 of 2,000 trapezoids under a squeeze did).
    """
    stats = DriveStats()
    t_end = np.broadcast_to(np.asarray(t_end, dtype=float), t.shape)
    exponent = -1.0 / (stepper.order + 1.0)
    while active.any():
        if stats.iterations >= max_iterations:
            stats.capped = True
            break
        stats.iterations += 1
        idx = np.flatnonzero(active)
        ti = t[idx]
        hi = np.minimum(h[idx], t_end[idx] - ti)
        if max_move is not None:
            speed = np.abs(f[idx] / scale).max(axis=1)
            hi = np.minimum(hi, np.maximum(max_move / np.maximum(speed, 1e-300), h_min))
        ynew, err, fnew = stepper.step(rhs, idx, y[idx], ti, hi, f[idx])
        norm = np.abs(err / scale).max(axis=1) / tol
        finite = np.all(np.isfinite(ynew), axis=1) & np.isfinite(norm)
        norm = np.where(finite, norm, np.inf)
        accept = (norm <= 1.0) | ((hi <= h_min) & finite)
        factor = np.clip(0.9 * np.where(norm > 0, norm, 1e-10) ** exponent, 0.2, 5.0)
        h[idx] = np.clip(hi * factor, h_min, h_max)
        acc = idx[accept]
        stepper.record(acc, idx[~accept])
        if not acc.size:
            continue
        stats.steps += 1
        y[acc] = ynew[accept]
        t[acc] = ti[accept] + hi[accept]
        f[acc] = fnew[accept] if fnew is not None else rhs(y[acc], t[acc])
        te = t_end[acc]
        stop = t[acc] >= te - 1e-12 * np.maximum(1.0, te)
        if on_accept is not None:
            stop = stop | on_accept(acc)
        active[acc[stop]] = False
    return stats


def simulate(field: Field, part: Part, start_poses, duration=None,
             dynamics: Dynamics = Dynamics(), settle: SettleRule = DEFAULT_SETTLE, record=False,
             stop_when_settled=None, progress=None, max_iterations=MAX_ITERATIONS,
             arrival_band=None, workers=None):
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
    max_iterations : int
        Iteration cap; reaching it sets ``capped`` in the result.
    arrival_band : (float, float), optional
        ``(position m, angle rad)``: also report per part when its centroid and angle
        come to stay within these of where the run leaves them (``arrival_times``): as
        good as final, long before a part that creeps within the band settles.
    workers : Workers, optional
        Processes to split a large batch over (the same results, bit for bit).

    Returns
    -------
    SimulationResult
    """
    starts = _checked_starts(start_poses, field, duration)
    if split_over(workers, len(starts)):
        args = (field, part, duration, dynamics, settle, record, stop_when_settled,
                max_iterations, arrival_band)
        return SimulationResult.joined(workers.map_runs(_simulate_run, starts, args, progress))
    if stop_when_settled is None:
        stop_when_settled = not field.time_varying
    n = len(starts)
    r = part.mass.radius
    tau, speed_tol, dwell, t_end = _time_scales(field, part, dynamics, settle, duration)
    rhs = FieldRHS(field, part, dynamics, duration=duration if field.time_varying else None)
    scale = np.array([r, r, 1.0])  # positions count in part radii, angles in radians
    stepper = BogackiShampine() if field.time_varying else Rosenbrock2(n, scale)
    y = np.column_stack([part.centroid_world(starts), starts[:, 2]])
    t = np.zeros(n)
    h = np.full(n, min(0.01 * tau, t_end if t_end > 0 else 0.01 * tau))
    h_max = max(50.0 * tau if stepper.stiff else 0.5 * dwell, 1e-12)
    f = rhs(y, t) if n else np.zeros((0, 3))
    tracker = SettleTracker(f, r, speed_tol, dwell, settle.distance_tol, scale)
    active = np.ones(n, dtype=bool) if t_end > 0 else np.zeros(n, dtype=bool)
    trajectories = [[np.array([0.0, *starts[i]])] for i in range(n)] if record else []
    visits = [(np.arange(n), np.zeros(n), y.copy())] if arrival_band is not None else []

    def on_accept(acc):
        done = tracker.update(acc, t[acc], f[acc], stepper)
        if arrival_band is not None:
            visits.append((acc.copy(), t[acc].copy(), y[acc].copy()))
        if record:
            _record(trajectories, part, y, t, acc)
        if progress is not None:
            progress(_share_done(active, acc, done, t, t_end, stop_when_settled))
        return done if stop_when_settled else np.zeros_like(done)

    stats = drive(stepper, rhs, y, t, f, h, t_end, active, tol=settle.rtol, scale=scale,
                  h_min=1e-9 * tau, h_max=h_max, on_accept=on_accept,
                  max_iterations=max_iterations, max_move=MAX_MOVE)
    final = _final_poses(part, y)
    settled, settle_times = tracker.finish(t)
    trajs = [np.vstack(tr) for tr in trajectories] if record else []
    arrivals = _arrival_times(visits, y, arrival_band) if arrival_band is not None else None
    return SimulationResult(final=final, settled=settled, settle_times=settle_times,
                            end_time=float(t.max()) if n else 0.0, trajectories=trajs,
                            steps=stats.steps, capped=stats.capped, arrival_times=arrivals)


def _simulate_run(starts, field, part, duration, dynamics, settle, record, stop_when_settled,
                  max_iterations, arrival_band):
    """One run of a split batch, in a worker process."""
    return simulate(field, part, starts, duration, dynamics, settle, record=record,
                    stop_when_settled=stop_when_settled, max_iterations=max_iterations,
                    arrival_band=arrival_band)


def _record(trajectories, part, y, t, acc):
    """Append the accepted parts' poses ``[t, x, y, theta]`` to their trajectories."""
    poses_now = part.pose_from_centroid(y[acc, :2], y[acc, 2])
    for j, i in enumerate(acc):
        trajectories[i].append(np.array([t[i], *poses_now[j]]))


def _final_poses(part, y):
    """Body-origin poses of centroid states ``y`` (P, 3), angles wrapped."""
    final = (part.pose_from_centroid(y[:, :2], y[:, 2]) if len(y) else np.zeros((0, 3))).copy()
    final[:, 2] = wrap_angle(final[:, 2])
    return final


def _time_scales(field, part, dynamics, settle, duration):
    """``(tau, speed_tol, dwell, t_end)`` of a run (s, m/s, s, s): the field's
    characteristic time and the settle rule's figures at that scale."""
    r = part.mass.radius
    tau = characteristic_time(field, part, dynamics)
    if not math.isfinite(tau):  # a zero field: nothing moves
        tau = 1.0 if duration is None else max(duration, 1e-12)
    speed_tol = settle.speed_tol if settle.speed_tol is not None else 1e-4 * r / tau
    dwell = settle.dwell if settle.dwell is not None else 2.0 * tau
    t_end = duration if duration is not None else settle.max_time_factor * tau
    return tau, speed_tol, dwell, t_end


def _share_done(active, acc, done, t, t_end, stop_when_settled):
    """The share of the run done: finished parts count whole, the others by time."""
    still = active.copy()
    still[acc[done]] = not stop_when_settled
    still[acc[t[acc] >= t_end - 1e-12 * max(1.0, t_end)]] = False
    return float(np.mean(np.where(still, t / t_end if t_end > 0 else 1.0, 1.0)))


def _checked_starts(start_poses, field, duration):
    """``start_poses`` as a finite ``(P, 3)`` array; ValueError for bad poses, a morph
    without a duration, or a duration that is not finite and non-negative."""
    starts = np.atleast_2d(np.asarray(start_poses, dtype=float))
    if starts.ndim != 2 or starts.shape[1] != 3 or not np.all(np.isfinite(starts)):
        raise ValueError(f"start poses must be finite with shape (P, 3), got {starts.shape}")
    if field.time_varying and duration is None:
        raise ValueError("a time-varying (morph) field needs a step duration")
    if duration is not None and not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be finite and >= 0, got {duration}")
    return starts


def _arrival_times(visits, y_end, band):
    """Per member, the first visited time after which every visited state lies within
    ``band = (position, angle)`` of the member's end state ``y_end`` (centroid, theta)."""
    idx = np.concatenate([v[0] for v in visits])
    times = np.concatenate([v[1] for v in visits])
    ys = np.concatenate([v[2] for v in visits])
    d = ys - y_end[idx]
    outside = (np.hypot(d[:, 0], d[:, 1]) > band[0]) | (np.abs(d[:, 2]) > band[1])
    n = len(y_end)
    last_out = np.full(n, -np.inf)
    np.maximum.at(last_out, idx[outside], times[outside])
    later = times > last_out[idx]
    arrival = np.full(n, np.inf)
    np.minimum.at(arrival, idx[later], times[later])
    return np.where(np.isfinite(arrival), arrival, times.max(initial=0.0))


class Stepper:
    """Advances many parts through whatever field is applied, tick by tick (the loop of
    an array driver), with the same stepper and step-size control as :func:`simulate`.
    Keeps each part's step size and Jacobian between ticks, so a tick costs about one
    ROS2 step; a new field invalidates the Jacobians.

    Parameters
    ----------
    part : Part
    poses : array_like (P, 3)
    dynamics : Dynamics
    rtol : float
        Local error tolerance (part radii / radians).
    max_iterations : int
        Iteration cap of one tick; :meth:`advance` reports when it is reached.
    """

    def __init__(
        self,
        part: Part,
        poses,
        dynamics: Dynamics = Dynamics(),
        rtol=STREAMING_RTOL,
        max_iterations=10_000,
    ):
        self.part, self.dynamics, self.rtol = part, dynamics, rtol
        self.max_iterations = max_iterations
        self.scale = np.array([part.mass.radius, part.mass.radius, 1.0])
        self.set_poses(poses)

    def set_poses(self, poses):
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        self.y = np.column_stack([self.part.centroid_world(poses), poses[:, 2]])
        self.h = np.full(len(poses), np.nan)
        self.stepper = Rosenbrock2(len(poses), self.scale)
        self._field = None
        self._last = None

    @property
    def poses(self):
        p = self.part.pose_from_centroid(self.y[:, :2], self.y[:, 2])
        p[:, 2] = wrap_angle(p[:, 2])
        return p

    def advance(self, field: Field | None, dt, s=None, invalidate=True) -> DriveStats:
        """Move every part ``dt`` seconds under ``field`` (None: nothing moves); returns
        the tick's :class:`DriveStats` (``capped`` when the iteration cap stopped it).
        ``invalidate=False`` keeps the Jacobians across a change of field (the frames of
        a duty cycle: the W-method stays stable and of order 2 with any Jacobian)."""
        n = len(self.y)
        if field is None or dt <= 0 or not n:
            return DriveStats()
        rhs = FieldRHS(field, self.part, self.dynamics, s=s)
        if field is not self._field:
            if invalidate:
                self.stepper.invalidate()
            self._field = field
        tau = characteristic_time(field, self.part, self.dynamics)
        if not math.isfinite(tau):
            return DriveStats()  # a zero field: nothing moves
        t = np.zeros(n)
        f = self._derivative(rhs, field, s, t)
        h = np.where(np.isnan(self.h), min(dt, 0.01 * tau), self.h)
        stats = drive(
            self.stepper,
            rhs,
            self.y,
            t,
            f,
            h,
            dt,
            np.ones(n, dtype=bool),
            tol=self.rtol,
            scale=self.scale,
            h_min=1e-9 * min(dt, tau),
            h_max=50.0 * tau,
            max_iterations=self.max_iterations,
        )
        self.h = h
        self._last = (field, s, self.y.copy(), f.copy())
        return stats

    def _derivative(self, rhs, field, s, t):
        """``rhs`` at the current states, reusing the last tick's final derivative for
        parts that have not moved since (a contact solver moves only some)."""
        last = getattr(self, "_last", None)
        if last is None or last[0] is not field or last[1] != s or len(last[2]) != len(self.y):
            return rhs(self.y, t)
        moved = np.any(np.abs(self.y - last[2]) > 1e-12 * self.scale, axis=1)
        f = last[3].copy()
        if moved.any():
            f[moved] = rhs(self.y[moved], t[moved])
        return f
