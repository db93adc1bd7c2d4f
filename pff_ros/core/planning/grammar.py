"""Manipulation grammars for devices with a small vocabulary (§6.2, Def. 13, Prop. 14).

A *finite field operator* is a field sequence that leaves any part, from any start, in
one of finitely many equilibria.  Given m operators, the transition table says where each
equilibrium of operator i goes under operator j (found by simulation); a breadth-first
search over sets of possible equilibria then finds the shortest operator sequence that
leaves one equilibrium (up to the part's symmetry), or reports that none exists and the
smallest set reachable.  Cost O(m^2 E (s(n) + 2^E)).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from ..geometry.part import Part
from ..physics.dynamics import PLANNING_SETTLE, Dynamics, simulate


@dataclass
class Operator:
    """A named finite field operator: fields applied in sequence.  ``realised`` are the
    fields the device actually produces (default: the fields themselves)."""

    name: str
    fields: list
    realised: list | None = None

    def sim_fields(self):
        return self.realised if self.realised is not None else self.fields


@dataclass
class TransitionTable:
    """Equilibria of each operator, where each goes under each operator, and the step
    durations that cover every simulated transition."""

    part: Part
    operators: list
    equilibria: list  # per operator: (E_i, 3) poses
    table: list  # table[i][e][j] -> tuple of equilibrium indices under operator j
    durations: list  # per operator: one duration per field
    symmetry_order: int = 1
    notes: list = dc_field(default_factory=list)

    @property
    def sizes(self):
        return [len(e) for e in self.equilibria]

    def steps(self, sequence):
        """The strategy steps of an operator sequence: each operator's fields with the
        durations that cover every simulated transition."""
        from ..run.strategy import Step

        return [
            Step(f, d)
            for i in sequence
            for f, d in zip(self.operators[i].fields, self.durations[i])
        ]

    def final_poses(self, plan):
        """The equilibria a :class:`GrammarPlan` can end in, ``(E, 3)``."""
        return self.equilibria[plan.sequence[-1]][list(plan.final_set)]


def _match(part, poses, reps, k, pos_tol, ang_tol, fixed=None):
    """Index of the representative each pose matches (-1 if none).  ``fixed``: a unit
    vector; when given only the centroid offset along it counts (translation across it
    is free, as along a row device's squeeze line)."""
    if len(reps) == 0:
        return np.full(len(poses), -1)
    cp, cr = part.centroid_world(poses), part.centroid_world(reps)
    period = 2.0 * math.pi / k
    gap = cp[:, None] - cr[None]
    dpos = np.linalg.norm(gap, axis=-1) if fixed is None else np.abs(gap @ np.asarray(fixed))
    dang = np.abs(
        np.mod(poses[:, None, 2] - reps[None, :, 2] + 0.5 * period, period) - 0.5 * period
    )
    score = np.maximum(dpos / pos_tol, dang / ang_tol)
    best = np.argmin(score, axis=1)
    return np.where(score[np.arange(len(poses)), best] <= 1.0, best, -1)


def _run_operator(op, part, starts, dynamics, settle, margin, durations=None, jitter=None):
    """Push starts through an operator's fields until settled; returns final poses and
    the duration each field needed (longest settle time, times 1 + margin).  ``jitter``
    ``(P, 3)`` offsets are added before every field: a device never hands a part over
    exactly, and an exact hand-over onto an unstable equilibrium would hide fragility."""
    poses = starts
    needed = []
    for i, fld in enumerate(op.sim_fields()):
        if jitter is not None:
            poses = poses + jitter
        res = simulate(
            fld, part, poses, None if durations is None else durations[i], dynamics, settle
        )
        if durations is None and not res.settled.all():
            raise ValueError(
                f"operator {op.name}: field {i + 1} does not settle from "
                f"{int((~res.settled).sum())} of {len(poses)} states"
            )
        needed.append(
            float(np.nanmax(res.settle_times) * (1.0 + margin)) if res.settled.any() else 0.0
        )
        poses = res.final
    return poses, needed


_TABLES = {}


def _table_key(
    part, operators, workspace, dynamics, samples, seed, position_tol, angle_tol, jitter_deg,
    fixed=None,
):
    import json

    ops = json.dumps(
        [
            [
                op.name,
                [f.to_json() for f in op.fields],
                [
                    type(f).__name__ + repr(getattr(f, "forces", np.zeros(0)).sum())
                    for f in op.sim_fields()
                ],
            ]
            for op in operators
        ],
        sort_keys=True,
        default=float,
    )
    return (
        json.dumps(part.to_json(), sort_keys=True),
        ops,
        repr(workspace),
        repr(dynamics),
        samples,
        seed,
        position_tol,
        angle_tol,
        jitter_deg,
        None if fixed is None else repr(np.round(np.asarray(fixed, dtype=float), 15).tolist()),
    )


def build_table(
    part: Part,
    operators,
    workspace,
    dynamics=Dynamics(),
    settle=PLANNING_SETTLE,
    samples=48,
    seed=0,
    position_tol=None,
    angle_tol=0.02,
    margin=0.25,
    progress=None,
    jitter_deg=2.0,
    cache=True,
    fixed=None,
) -> TransitionTable:
    """Cached per (part, vocabulary, workspace, dynamics, sampling); see :func:`_build_table`."""
    key = _table_key(
        part, operators, workspace, dynamics, samples, seed, position_tol, angle_tol, jitter_deg,
        fixed,
    )
    if cache and key in _TABLES:
        if progress:
            progress(1.0)
        return _TABLES[key]
    table = _build_table(
        part,
        operators,
        workspace,
        dynamics,
        settle,
        samples,
        seed,
        position_tol,
        angle_tol,
        margin,
        progress,
        jitter_deg,
        fixed,
    )
    if cache:
        _TABLES[key] = table
    return table


def plan_table(part, operators, ctx, opts, progress=None, fixed=None) -> TransitionTable:
    """:func:`build_table` with the settings of planner options ``opts`` on device
    context ``ctx`` (tolerances as :func:`~pff_ros.core.planning.plan_context.plan_tolerances`)."""
    from .plan_context import plan_tolerances

    pos_tol, ang_tol = plan_tolerances(part, opts)
    return build_table(part, operators, ctx.workspace, ctx.dynamics, opts.settle,
                       opts.duration_samples, opts.seed, pos_tol, ang_tol,
                       opts.duration_margin, progress, fixed=fixed)


def _build_table(part: Part, operators, workspace, dynamics=Dynamics(), settle=PLANNING_SETTLE,
                 samples=48, seed=0, position_tol=None, angle_tol=0.02, margin=0.25,
                 progress=None, jitter_deg=2.0, fixed=None) -> TransitionTable:
    """Equilibria of every operator from ``samples`` random starts, then where every
    equilibrium of every operator goes under every operator, by simulation.

    States are perturbed by up to ``jitter_deg`` and 2% of a pixel-free tolerance before
    each field, and every transition is tried from the exact equilibrium and from turns of
    -jitter and +jitter: a transition whose outcome depends on that is recorded as the
    set of its outcomes (so the search never relies on a knife-edge hand-over).
    ``fixed`` (a unit vector, or one per operator) compares positions only along it:
    equilibria that differ by a translation across it are one (a row device's free x, the
    position along a plate's nodal line).
    """
    rng = np.random.default_rng(seed)
    per_op = _per_operator(fixed, len(operators))
    k = part.symmetry_order()
    pos_tol = position_tol if position_tol is not None else 0.02 * part.mass.radius
    starts = workspace.random_starts(part, samples, rng)
    j_ang = math.radians(jitter_deg)
    m = len(operators)
    eqs, durations = [], []
    total = 2 * m
    done = 0

    def shake(n):
        return np.column_stack(
            [rng.uniform(-0.1, 0.1, (n, 2)) * pos_tol, rng.uniform(-j_ang, j_ang, n)]
        )

    for j, op in enumerate(operators):
        final, needed = _run_operator(
            op, part, starts, dynamics, settle, margin, jitter=shake(len(starts))
        )
        eqs.append(_distinct(part, final, np.zeros((0, 3)), k, pos_tol, angle_tol, per_op[j]))
        durations.append(needed)
        done += 1
        if progress:
            progress(done / total)
    turns = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -j_ang], [0.0, 0.0, j_ang]])
    outcomes = [[[set() for _ in range(m)] for _ in range(len(eqs[i]))] for i in range(m)]
    for j, op in enumerate(operators):
        owner = [(i, e) for i in range(m) for e in range(len(eqs[i]))]
        batch = np.vstack([eqs[i][e][None] + turns for i, e in owner])
        final, needed = _run_operator(op, part, batch, dynamics, settle, margin)
        durations[j] = [max(a, b) for a, b in zip(durations[j], needed)]
        idx = _match(part, final, eqs[j], k, pos_tol, angle_tol, per_op[j])
        for pose in final[idx < 0]:  # an equilibrium the random sample missed: add it
            if _match(part, pose[None], eqs[j], k, pos_tol, angle_tol, per_op[j])[0] < 0:
                eqs[j] = np.vstack([eqs[j], pose])
                outcomes[j].append([set() for _ in range(m)])
        idx = _match(part, final, eqs[j], k, pos_tol, angle_tol, per_op[j])
        for n, (i, e) in enumerate(owner):
            outcomes[i][e][j].update(int(t) for t in idx[3 * n : 3 * n + 3])
        done += 1
        if progress:
            progress(done / total)
    # equilibria added late get their own rows
    def late_row(i, e, j):
        final, _ = _run_operator(operators[j], part, eqs[i][e][None] + turns, dynamics, settle,
                                 margin, durations[j])
        return _match(part, final, eqs[j], k, pos_tol, angle_tol, per_op[j])

    notes = _fill_late_rows(outcomes, operators, late_row)
    fragile = sum(len(o) > 1 for row in outcomes for eqrow in row for o in eqrow)
    if fragile:
        notes.append(
            f"{fragile} transition(s) depend on +-{jitter_deg:g} deg and count as all their "
            "outcomes"
        )
    table = [
        [[tuple(sorted(o - {-1})) or (0,) for o in eqrow] for eqrow in row] for row in outcomes
    ]
    return TransitionTable(part, list(operators), eqs, table, durations, k, notes)


def _distinct(part, poses, reps, k, pos_tol, angle_tol, fixed):
    """``reps`` (N, 3) with every pose of ``poses`` that matches none of them added."""
    for pose in poses:
        if _match(part, pose[None], reps, k, pos_tol, angle_tol, fixed)[0] < 0:
            reps = np.vstack([reps, pose])
    return reps


def _fill_late_rows(outcomes, operators, outcome_of):
    """Fill every transition not yet tried (an equilibrium found only as an outcome) with
    ``outcome_of(i, e, j)``: the equilibria of operator ``j`` that equilibrium ``e`` of
    operator ``i`` goes to.  Returns a note per equilibrium row filled."""
    notes = []
    for i, rows in enumerate(outcomes):
        for e, row in enumerate(rows):
            for j, cell in enumerate(row):
                if cell:
                    continue
                cell.update(int(t) for t in outcome_of(i, e, j))
                notes.append(
                    f"operator {operators[i].name}: equilibrium {e} found only as an outcome"
                )
    return notes


def _per_operator(fixed, m):
    """``fixed`` as one entry (None or a unit vector) per operator."""
    if fixed is None:
        return [None] * m
    arr = np.asarray(fixed, dtype=float)
    return [arr] * m if arr.ndim == 1 else [row for row in arr]


@dataclass
class GrammarPlan:
    """Shortest operator sequence (indices into the table's operators), whether it leaves
    one equilibrium, and the size of the final set."""

    sequence: list
    unique: bool
    final_set: tuple
    explored: int


def search(table: TransitionTable, max_length=12) -> GrammarPlan:
    """Breadth-first search over (operator, set of equilibria) states (Prop. 14)."""
    m = len(table.operators)
    start = [(j, tuple(range(len(table.equilibria[j])))) for j in range(m)]
    parent = {}
    queue = deque()
    for j, s in start:
        key = (j, s)
        if key not in parent:
            parent[key] = None
            queue.append((key, 1))
    best = min(start, key=lambda st: len(st[1]))
    explored = 0
    while queue:
        (j, s), depth = queue.popleft()
        explored += 1
        if len(s) < len(best[1]):
            best = (j, s)
        if len(s) == 1:
            return GrammarPlan(_path(parent, (j, s)), True, s, explored)
        if depth >= max_length:
            continue
        for k in range(m):
            nxt = tuple(sorted(set().union(*(table.table[j][e][k] for e in s))))
            key = (k, nxt)
            if key not in parent:
                parent[key] = (j, s)
                queue.append((key, depth + 1))
    return GrammarPlan(_path(parent, best), False, best[1], explored)


def _path(parent, key):
    seq = []
    while key is not None:
        seq.append(key[0])
        key = parent[key]
    return seq[::-1]
