"""Foot contact (Eqs. 7-8): Newton restitution on the normal velocity, Coulomb friction on the tangential.

Feet below ground, or touching and approaching it, get impulses solved over all contacts
at once: restitution on the normal velocity (Eq. 7, :func:`restitution_target`) and a
Coulomb impulse bounded by ``c_f`` times the normal impulse on the tangential velocity
(Eq. 8, :func:`coulomb_bound`; the paper's form for equal effective masses). The solve is
exact, by active sets (each foot pressed and stuck, sliding, or apart; the inverses of
recent statuses' systems kept), with projected Gauss-Seidel as its fallback and for
adhesion.

Impacts (a foot landing) slower than the resting threshold are plastic, and a foot resting
since the interval began takes no restitution at all (its approach is what its contact
force would have stopped within the step), so resting contact neither chatters nor loops
(no Zeno); a position projection that moves no velocity removes penetration beyond the
slop. A resting foot's force acts over the whole step, through the leg modes' dampers and
springs as well: its impulse is applied through the response to a force held over the
step (``HELD``), an impact's through ``M^-1`` (``IMPACT``); with ``M^-1`` alone the
dampers' share is missed, an error first order in the step. Over part of a step (split at
a touchdown) a resting foot's impulse goes through the two in proportion to the part
(``MIXED``: they agree to first order in the interval), and so in any solve where resting
feet and an impact meet.

With a pull-off force ``F_a`` (foot adhesion, 0 in the paper's model) an attached foot also
resists separation, by a tensile impulse of at most ``F_a dt``, and friction is bounded by
``c_f (N + F_a)`` (adhesion-controlled friction, DMT). While it holds, the foot's rise
within the step is projected back (its height, not its velocity), so that the grip does
not depend on the time step.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from .feet import foot_state
from .layout import FASTMATH, HELD, HELD_POSITION, IMPACT, MIXED, S_ADHESION, S_CF, S_CR, S_DT, S_SLOP, S_VREST
from .linalg import greater, lesser, lu_factor, lu_solve

PGS_ITERATIONS = 30
PGS_TOLERANCE = 1e-7  # m/s

# A foot's status in the exact contact solve: pressed and stuck, or pressed and sliding
# with the friction impulse at +c_f or -c_f times the normal one
ST_OFF, ST_STICK, ST_SLIDE_POS, ST_SLIDE_NEG, ST_APART = -1, 0, 1, 2, 3  # APART: active, no impulse
EXACT_ATTEMPTS = 4  # active-set corrections before the contact solve falls back to Gauss-Seidel
EXACT_SLOTS = 32  # systems kept (inverted), one per status of the feet and kind of solve (a gait cycles through a few)
# (one more slot holds a mixed solve's system, factored for that solve and not kept)


class ExactWorkspace(NamedTuple):
    """What :func:`exact_contacts` keeps between solves: the feet's statuses and the kept inverses."""

    status: np.ndarray  # (legs,) int8: each foot's status in the solve at hand
    slot_status: np.ndarray  # (slots + 1, legs) int8: the status each slot was factored for
    slot_key: np.ndarray  # (slots + 1,) int64: its hash (-1: empty; always so for the last, mixed one)
    slot_next: np.ndarray  # (1,) int64: the slot to fill next (the oldest)
    slot_inv: np.ndarray  # (slots + 1, rows, rows): the inverse of each slot's system
    lu: np.ndarray  # (rows, rows): a system being inverted, its LU factors
    slot_unknown: np.ndarray  # (slots + 1, rows) int64: the contact row of each unknown
    slot_m: np.ndarray  # (slots + 1,) int64: the number of unknowns
    rhs: np.ndarray  # (rows,)
    solution: np.ndarray  # (rows,)
    column: np.ndarray  # (rows,): a column of an inverse
    last: np.ndarray  # (legs,) int8: each foot's status in the last solve, the next guess
    carried: np.ndarray  # (rows,) int64: assembly, the row a sliding foot's friction is on
    coef: np.ndarray  # (rows,): assembly, its share of the normal impulse
    piv: np.ndarray  # (rows,) int64: the pivots of the system being inverted


@nb.njit(cache=True)
def exact_workspace(n_legs: int) -> ExactWorkspace:
    """An empty :class:`ExactWorkspace` for ``n_legs`` feet."""
    rows = 2 * n_legs
    return ExactWorkspace(
        np.zeros(n_legs, dtype=np.int8),
        np.zeros((EXACT_SLOTS + 1, n_legs), dtype=np.int8),
        np.full(EXACT_SLOTS + 1, -1, dtype=np.int64),
        np.zeros(1, dtype=np.int64),
        np.zeros((EXACT_SLOTS + 1, rows, rows)),
        np.zeros((rows, rows)),
        np.zeros((EXACT_SLOTS + 1, rows), dtype=np.int64),
        np.zeros(EXACT_SLOTS + 1, dtype=np.int64),
        np.zeros(rows),
        np.zeros(rows),
        np.zeros(rows),
        np.full(n_legs, ST_OFF, dtype=np.int8),
        np.zeros(rows, dtype=np.int64),
        np.zeros(rows),
        np.zeros(rows, dtype=np.int64),
    )


class ContactWork(NamedTuple):
    """Work arrays of the contact solve (allocated once per :func:`~.step.advance`)."""

    lam: np.ndarray  # (rows,): impulses (normal, friction) per foot
    vfeet: np.ndarray  # (rows,): contact row velocities
    target: np.ndarray  # (legs,): normal velocity each foot is to leave with (Eq. 7)
    v_before: np.ndarray  # (legs,): normal velocity before the solve
    tau: np.ndarray  # (legs,): how long ago a late impact happened
    active: np.ndarray  # (legs,) bool
    active_list: np.ndarray  # (legs,) int64
    foot_h: np.ndarray  # (legs,): height over the ground
    foot_vy: np.ndarray  # (legs,): velocities over the ground
    foot_vz: np.ndarray  # (legs,)
    inv_diag: np.ndarray  # (IMPACT/HELD, rows): the Delassus diagonals inverted
    exact: ExactWorkspace
    mixed_operator: np.ndarray  # (rows, rows): a MIXED solve's operator
    mixed_inv_diag: np.ndarray  # (rows,)
    held_share: np.ndarray  # (legs,): of a whole step's held force, each foot's share in this solve
    in_contact: np.ndarray  # (legs,) bool: touched the ground in this step
    imp_acc: np.ndarray  # (legs, 2): impulses since the last recorded sample


@nb.njit(cache=True)
def contact_work(delassus: np.ndarray) -> ContactWork:
    """Zeroed :class:`ContactWork` for a robot with these Delassus matrices."""
    rows = delassus.shape[1]
    n_legs = rows // 2
    # the Delassus matrices are constant: their diagonals inverted once, not per step
    inv_diag = np.empty((delassus.shape[0], rows))
    for kind in range(delassus.shape[0]):
        for k in range(rows):
            inv_diag[kind, k] = 1.0 / delassus[kind, k, k]
    return ContactWork(
        np.zeros(rows),
        np.zeros(rows),
        np.zeros(n_legs),
        np.zeros(n_legs),
        np.zeros(n_legs),
        np.zeros(n_legs, dtype=np.bool_),
        np.zeros(n_legs, dtype=np.int64),
        np.zeros(n_legs),
        np.zeros(n_legs),
        np.zeros(n_legs),
        inv_diag,
        exact_workspace(n_legs),
        np.zeros((rows, rows)),
        np.ones(rows),
        np.zeros(n_legs),
        np.zeros(n_legs, dtype=np.bool_),
        np.zeros((n_legs, 2)),
    )


@nb.njit(cache=True, inline="always")
def restitution_target(cr, vz, v_rest, impact):
    """Eq. 7: the normal velocity a foot leaves the ground with, ``-c_r v_z`` for an impact.

    Plastic (0) for a foot already resting, or landing slower than the resting threshold.
    """
    return -cr * vz if impact and vz < -v_rest else 0.0


@nb.njit(cache=True, inline="always")
def coulomb_bound(cf, normal):
    """Eq. 8: the largest friction impulse a normal impulse ``normal`` allows, ``c_f N``."""
    return cf * normal


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _status_key(status, kind):
    """A hash of the feet's statuses and the kind of solve (wraps for many legs; slots compare in full)."""
    key = 0
    for j in range(status.shape[0]):
        key = key * 5 + (status[j] + 1)
    return 2 * key + kind  # an impact's system and a held force's differ


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _kept_slot(ws, key):
    """The kept slot factored for the statuses in ``ws.status``, or -1."""
    n_legs = ws.status.shape[0]
    for q in range(ws.slot_key.shape[0] - 1):
        if ws.slot_key[q] == key:
            same = True
            for j in range(n_legs):
                if ws.slot_status[q, j] != ws.status[j]:
                    same = False
            if same:
                return q
    return -1


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _factor_status(ws, slot, keep, key, n_active, active_list, delassus, cf):
    """Assemble the linear system of the statuses in ``ws.status`` into ``slot`` and factor it; False if singular.

    The unknowns are each pressed foot's normal impulse and a stuck one's friction; a
    sliding foot's normal impulse carries its friction, +-c_f of it. A kept slot stores
    the inverse (a solve is then one product, no chain of dependent divisions).
    """
    status = ws.status
    lu = ws.lu
    unknown = ws.slot_unknown[slot]
    carried = ws.carried
    coef = ws.coef
    m = 0
    for a in range(n_active):
        j = active_list[a]
        if status[j] != ST_APART:
            unknown[m] = 2 * j
            m += 1
            if status[j] == ST_STICK:
                unknown[m] = 2 * j + 1
                m += 1
    for c in range(m):
        k = unknown[c]
        st = status[k // 2]
        sliding = k % 2 == 0 and st != ST_STICK
        carried[c] = k + 1 if sliding else k
        coef[c] = (cf if st == ST_SLIDE_POS else -cf) if sliding else 0.0
    for c in range(m):
        d_col = delassus[unknown[c]]
        d_carried = delassus[carried[c]]
        for r in range(m):
            lu[r, c] = d_col[unknown[r]] + coef[c] * d_carried[unknown[r]]
    if not lu_factor(lu, m, ws.piv):
        return False
    ws.slot_m[slot] = m
    if keep:
        inverse = ws.slot_inv[slot]
        column = ws.column
        for c in range(m):
            for r in range(m):
                column[r] = 1.0 if r == c else 0.0
            lu_solve(lu, m, ws.piv, column)
            for r in range(m):
                inverse[r, c] = column[r]
        for j in range(status.shape[0]):
            ws.slot_status[slot, j] = status[j]
        ws.slot_key[slot] = key
    return True


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _solve_status(ws, slot, keep, n_active, active_list, vfeet, target, cf, lam):
    """The impulses ``lam`` the statuses in ``ws.status`` give, from ``slot``'s inverse (or factors)."""
    m = ws.slot_m[slot]
    unknown = ws.slot_unknown[slot]
    inverse = ws.slot_inv[slot]
    rhs = ws.rhs
    solution = ws.solution
    status = ws.status
    for r in range(m):
        row = unknown[r]
        rhs[r] = (target[row // 2] if row % 2 == 0 else 0.0) - vfeet[row]
    if keep:
        for r in range(m):
            total = 0.0
            for c in range(m):
                total += inverse[r, c] * rhs[c]
            solution[r] = total
    else:
        for r in range(m):
            solution[r] = rhs[r]
        lu_solve(ws.lu, m, ws.piv, solution)
    for a in range(n_active):
        j = active_list[a]
        lam[2 * j] = 0.0
        lam[2 * j + 1] = 0.0
    for r in range(m):
        lam[unknown[r]] = solution[r]
    for a in range(n_active):
        j = active_list[a]
        st = status[j]
        if st == ST_SLIDE_POS or st == ST_SLIDE_NEG:
            lam[2 * j + 1] = (1.0 if st == ST_SLIDE_POS else -1.0) * coulomb_bound(cf, lam[2 * j])


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _correct_statuses(status, n_active, active_list, vfeet, target, delassus, cf, inv_diag, lam, pressed):
    """Flip every foot whose impulses break its status; True if any did.

    The solution stands if it is what the status assumed: no foot pulled, every stuck foot
    inside its friction cone, every sliding foot's friction opposing its slip, no foot
    apart approaching.
    """
    n_rows = vfeet.shape[0]
    broken = False
    for a in range(n_active):
        j = active_list[a]
        kn = 2 * j
        kt = kn + 1
        st = status[j]
        if st == ST_APART:  # no impulse: it must not approach faster than its target allows
            v_n = vfeet[kn]
            for i in range(n_rows):  # inactive rows hold zero impulse
                v_n += delassus[i, kn] * lam[i]
            if v_n < target[j] - PGS_TOLERANCE:
                status[j] = pressed
                broken = True
        elif lam[kn] * delassus[kn, kn] < -PGS_TOLERANCE:  # the ground would pull
            status[j] = ST_APART
            broken = True
        elif st == ST_STICK:
            if abs(lam[kt]) > coulomb_bound(cf, lam[kn]) + PGS_TOLERANCE * inv_diag[kt]:  # outside the friction cone
                status[j] = ST_SLIDE_POS if lam[kt] > 0.0 else ST_SLIDE_NEG
                broken = True
        elif cf > 0.0:  # (without friction a slip of either sign is consistent)
            v_t = vfeet[kt]
            for i in range(n_rows):
                v_t += delassus[i, kt] * lam[i]
            if (1.0 if st == ST_SLIDE_POS else -1.0) * v_t > PGS_TOLERANCE:  # friction would drive the slip
                status[j] = ST_STICK
                broken = True
    return broken


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def exact_contacts(n_active, active_list, vfeet, target, delassus, cf, inv_diag, lam, ws, kind):
    """The contact impulses (Eqs. 7-8) solved exactly by active sets; False to leave them to Gauss-Seidel.

    ``delassus[k, i]`` is the velocity change of contact row ``i`` per unit impulse on row
    ``k`` (symmetric for an impact's or a held force's operator; not for a ``MIXED`` one).

    Each active foot's status is guessed as it was in the last solve (a new one pressed and
    stuck): a pressed foot's normal row reaches its target (restitution or rest), a stuck
    foot's tangential row rest, a sliding foot's friction impulse is +-c_f times its normal
    one, and a foot apart takes no impulse. That is a linear system in the Delassus matrix.
    The status changes a few times a cycle and returns to a few patterns, so the inverses
    of the last ``EXACT_SLOTS`` statuses' systems are kept, and a step mostly costs one
    small matrix product instead of Gauss-Seidel sweeps or two triangular solves, whose back
    substitution is a chain of dependent divisions. A solution that breaks its statuses
    (:func:`_correct_statuses`) is solved again with the corrected ones, ``EXACT_ATTEMPTS``
    times at most. A ``MIXED`` solve's system is factored into the last slot for that solve
    alone and solved by its factors. ``ws`` is an :class:`ExactWorkspace`.
    """
    status = ws.status
    last = ws.last
    n_legs = status.shape[0]
    n_slots = ws.slot_key.shape[0] - 1  # the kept ones; the last is the mixed solves'
    keep = kind != MIXED
    for j in range(n_legs):
        status[j] = ST_OFF
    pressed = ST_STICK if cf > 0.0 else ST_SLIDE_POS  # without friction nothing sticks: no tangential impulse
    for a in range(n_active):
        j = active_list[a]
        status[j] = last[j] if last[j] != ST_OFF and last[j] != ST_STICK else pressed
    for _ in range(EXACT_ATTEMPTS):
        key = _status_key(status, kind)
        slot = _kept_slot(ws, key) if keep else n_slots
        if slot < 0 or not keep:  # a status not seen lately: assemble its system and factor it into the oldest slot
            if keep:
                slot = ws.slot_next[0]
                ws.slot_next[0] = (slot + 1) % n_slots
                ws.slot_key[slot] = -1
            if not _factor_status(ws, slot, keep, key, n_active, active_list, delassus, cf):
                return False
        _solve_status(ws, slot, keep, n_active, active_list, vfeet, target, cf, lam)
        if not _correct_statuses(status, n_active, active_list, vfeet, target, delassus, cf, inv_diag, lam, pressed):
            return True
    for a in range(n_active):  # what the rejected solves left
        j = active_list[a]
        lam[2 * j] = 0.0
        lam[2 * j + 1] = 0.0
    return False


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def gauss_seidel(n_active, active_list, contact_state, lam_warm, lam, vfeet, target, delassus, inv_diag, cf, pull_off):
    """Projected Gauss-Seidel over the active feet's rows (Eqs. 7-8), warm-started.

    ``lam`` is zero on entry; a foot resting since the last solve starts from the impulse it
    had then. ``delassus`` is impulse by row, as :func:`exact_contacts` takes it.
    """
    n_rows = vfeet.shape[0]
    for a in range(n_active):
        j = active_list[a]
        if contact_state[j] == 1 and target[j] == 0.0:
            for k in range(2 * j, 2 * j + 2):
                lk = lam_warm[k]
                if lk != 0.0:
                    lam[k] = lk
                    row = delassus[k]  # impulse k's effect on every row
                    for i in range(n_rows):  # all rows (contiguous); inactive rows go unread
                        vfeet[i] += row[i] * lk
    for _ in range(PGS_ITERATIONS):
        change = 0.0
        for a in range(n_active):
            j = active_list[a]
            kn = 2 * j
            kt = kn + 1
            # the normal row, then the tangential one with the normal change seen through the
            # foot's own 2x2 block: both in registers, and one update of the other rows after
            # them (the same Gauss-Seidel sequence, without a store and reload between the two)
            dl_n = (target[j] - vfeet[kn]) * inv_diag[kn]
            new = greater(-pull_off, lam[kn] + dl_n)
            dl_n = new - lam[kn]
            lam[kn] = new
            dl_t = -(vfeet[kt] + delassus[kn, kt] * dl_n) * inv_diag[kt]  # row kt's change by impulse kn
            bound = coulomb_bound(cf, new + pull_off)  # Eq. 8, with adhesion
            new = lesser(bound, greater(-bound, lam[kt] + dl_t))
            dl_t = new - lam[kt]
            lam[kt] = new
            if dl_n != 0.0 or dl_t != 0.0:
                row_n = delassus[kn]
                row_t = delassus[kt]
                for i in range(n_rows):
                    vfeet[i] += row_n[i] * dl_n + row_t[i] * dl_t
                change = greater(change, greater(abs(dl_n * row_n[kn]), abs(dl_t * row_t[kt])))
        if change < PGS_TOLERANCE:
            break


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _contact_set(dt, late, touch_leg, model, contact_state, lam_warm, work, pull_off):
    """Which feet take impulses now, with their targets (Eq. 7); returns their number and the kind of solve.

    A foot is active below ground, touching and approaching, landing now (``touch_leg``),
    or attached by adhesion. An impact (a foot landing now, or late) takes restitution; a
    foot in contact since the interval began approaches by what its held force would have
    stopped (a dt), no impact: plastic, whatever the step. The solve is ``HELD`` for a full
    step of resting feet, ``IMPACT`` for impacts alone, ``MIXED`` otherwise.
    """
    scalars = model.scalars
    cr = scalars[S_CR]
    v_rest = scalars[S_VREST]
    slop = scalars[S_SLOP]
    lam, vfeet, target, active, active_list = work.lam, work.vfeet, work.target, work.active, work.active_list
    n_active = 0
    share = dt / scalars[S_DT]  # of a whole step's held force, what a resting foot's impulse is
    held = share == 1.0  # a full step's forces: held, unless a foot lands
    resting = False
    for j in range(model.foot_jz.shape[0]):
        h = work.foot_h[j]
        vy = work.foot_vy[j]
        vz = work.foot_vz[j]
        active[j] = h < 0.0 or (h < slop and vz < 0.0) or (j == touch_leg and vz < 0.0)
        if pull_off > 0.0 and contact_state[j] == 1 and h < slop + greater(vz, 0.0) * dt:
            # attached: separating takes the pull-off force. The foot rose by about
            # v_z dt / 2 during the step, before the impulse could hold it; that rise
            # alone (it grows as dt^2) must not count as separation
            active[j] = True
        lam[2 * j] = 0.0
        lam[2 * j + 1] = 0.0
        if not active[j]:
            lam_warm[2 * j] = 0.0
            lam_warm[2 * j + 1] = 0.0
            vfeet[2 * j] = 0.0  # the dense row updates touch it; keep it bounded
            vfeet[2 * j + 1] = 0.0
        if active[j]:
            active_list[n_active] = j
            n_active += 1
            vfeet[2 * j] = vz
            vfeet[2 * j + 1] = vy
            work.v_before[j] = vz
            impact = contact_state[j] == 0 or j == touch_leg
            target[j] = restitution_target(cr, vz, v_rest, impact)
            work.tau[j] = lesser(dt, h / vz) if (late and h < 0.0 and vz < 0.0) else 0.0
            if impact or target[j] != 0.0:
                held = False
                work.held_share[j] = 0.0
            else:
                resting = True
                work.held_share[j] = share
    kind = HELD if held else (MIXED if resting else IMPACT)
    return n_active, kind


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _mixed_operator(n_active, active_list, delassus, work):
    """A ``MIXED`` solve's operator: each foot's impulse by its own response, row by row."""
    mixed_operator = work.mixed_operator
    n_rows = mixed_operator.shape[0]
    for a in range(n_active):
        j = active_list[a]
        w = work.held_share[j]
        for k in range(2 * j, 2 * j + 2):
            by_impact = delassus[IMPACT, k]
            by_held = delassus[HELD, k]
            row = mixed_operator[k]
            for i in range(n_rows):
                row[i] = by_impact[i] + w * (by_held[i] - by_impact[i])
            work.mixed_inv_diag[k] = 1.0 / row[k]


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _remember_statuses(last, n_active, active_list, lam, cf):
    """Each foot's status in this solve, the next solve's guess."""
    for j in range(last.shape[0]):
        last[j] = ST_OFF
    for a in range(n_active):
        j = active_list[a]
        l_n = lam[2 * j]
        l_t = lam[2 * j + 1]
        if not l_n > 0.0:
            last[j] = ST_APART
        elif abs(l_t) >= coulomb_bound(cf, l_n) * (1.0 - 1e-9) and cf > 0.0:
            last[j] = ST_SLIDE_POS if l_t > 0.0 else ST_SLIDE_NEG
        else:
            last[j] = ST_STICK


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _apply_impulses(n_active, active_list, dt, kind, x, v, model, contact_state, lam_warm, work):
    """Velocities and positions after the impulses ``work.lam``, each through its foot's response."""
    contact_response = model.contact_response
    response = contact_response[HELD if kind == HELD else IMPACT]
    moved = contact_response[HELD_POSITION]
    lam = work.lam
    tau = work.tau
    n_gen = x.shape[0]
    for a in range(n_active):
        j = active_list[a]
        kn = 2 * j
        l_n = lam[kn]
        l_t = lam[kn + 1]
        lam_warm[kn] = l_n
        lam_warm[kn + 1] = l_t
        row_n = response[kn]
        row_t = response[kn + 1]
        # how long an impulse has moved positions: a late impact since it happened (the
        # normal one of a resting foot so too, which puts the foot back on the ground).
        # Friction held over the step moves them by its own response (about dt / 2 times
        # the velocity's; with exactly that, a robot held by friction creeps); on a foot in
        # contact through a split step's interval it acted all along, as a constant force
        # would, by half the interval (otherwise a stuck foot creeps by a dt^2 / 2 a step)
        x_n = l_n * tau[j]
        w = work.held_share[j]  # (1 for every foot of a HELD solve, 0 for every foot of an IMPACT one)
        if w == 1.0:
            at_t = moved[kn + 1]
            x_t = l_t
        else:
            at_t = row_t
            x_t = l_t * (0.5 * dt if contact_state[j] == 1 else tau[j])
        if kind == MIXED and w != 0.0:  # (an impact's rows are the impact's alone)
            held_n = contact_response[HELD, kn]
            held_t = contact_response[HELD, kn + 1]
            for g in range(n_gen):
                v[g] += (row_n[g] + w * (held_n[g] - row_n[g])) * l_n + (row_t[g] + w * (held_t[g] - row_t[g])) * l_t
                x[g] += row_n[g] * x_n + at_t[g] * x_t
        else:
            for g in range(n_gen):  # both rows in one pass
                v[g] += row_n[g] * l_n + row_t[g] * l_t
                x[g] += row_n[g] * x_n + at_t[g] * x_t


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _project_positions(n_active, active_list, pull_off, x, v, model, n_modes, contact_state, lam):
    """Position projection (moves no velocity): penetration past the slop, an attached foot's rise."""
    slop = model.scalars[S_SLOP]
    n_body = model.a_eff_inv.shape[0]
    n_gen = x.shape[0]
    for _ in range(4):
        worst = 0.0
        for a in range(n_active):
            j = active_list[a]
            h, _, _, _, _, _, _ = foot_state(
                x, v, j, n_body, n_modes, model.foot_jz, model.foot_jy, model.clearance, model.mode_par
            )
            held = pull_off > 0.0 and contact_state[j] == 1 and lam[2 * j] > -pull_off
            if h < -slop or (held and h > slop):
                mu = ((-slop if h < 0.0 else slop) - h) / model.delassus[IMPACT, 2 * j, 2 * j]
                row = model.contact_response[IMPACT, 2 * j]
                for g in range(n_gen):
                    x[g] += row[g] * mu
                worst = greater(worst, abs(h) - slop)
        if worst < 0.01 * slop:
            break


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def _record_contacts(t_now, n_active, active_list, pull_off, contact_state, work, events, event_count):
    """Mark the feet in contact, add their impulses to the sample's, and log each touchdown."""
    lam = work.lam
    for a in range(n_active):
        j = active_list[a]
        if lam[2 * j] > 0.0 or (lam[2 * j] < 0.0 and lam[2 * j] > -pull_off):  # pressed, or held by adhesion
            work.in_contact[j] = True
            work.imp_acc[j, 0] += lam[2 * j]
            work.imp_acc[j, 1] += lam[2 * j + 1]
            if contact_state[j] == 0 and event_count[0] < events.shape[0]:
                ev = event_count[0]
                events[ev, 0] = t_now - work.tau[j]
                events[ev, 1] = j
                events[ev, 2] = work.v_before[j]
                events[ev, 3] = lam[2 * j]
                events[ev, 4] = lam[2 * j + 1]
                event_count[0] += 1
            contact_state[j] = 1


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def resolve_contacts(t_now, dt, late, touch_leg, x, v, model, n_modes, data, rec, work):
    """Contact impulses at ``t_now`` (Eqs. 7-8) on ``x``, ``v``; ``late``: penetrations happened inside the step.

    ``dt`` is the interval the impulses act over (for the adhesion bound and late timing).
    ``touch_leg`` (or -1) is a foot known to be touching down now, whatever the small
    error of its interpolated touchdown time leaves of its height. The feet's heights and
    velocities are in ``work.foot_h``, ``foot_vy``, ``foot_vz``.

    A foot resting since the interval began took its force over the interval: over a whole
    step its impulse acts through the held response; over part of one (the step split at a
    touchdown) through the impact's response and the held one's in proportion to the part
    (both agree to first order in the interval, so the damper's ``b dt / 2`` is kept), in a
    ``MIXED`` solve, as when resting feet and an impact meet in one solve.

    With ``late``, a foot found below ground is taken to have touched down ``h / v_z``
    ago, and moves on with its new velocity for that time (first-order impact timing).
    ``model``: :class:`~.layout.StepModel`; ``data``: :class:`~.layout.StepData`;
    ``rec``: :class:`~.layout.Recording`; ``work``: :class:`ContactWork`.
    """
    contact_state = data.contact_state
    cf = model.scalars[S_CF]
    pull_off = model.scalars[S_ADHESION] * dt  # largest tensile impulse an attached foot takes
    n_active, kind = _contact_set(dt, late, touch_leg, model, contact_state, data.lam_warm, work, pull_off)
    if n_active == 0:
        return
    active_list = work.active_list
    if kind == MIXED:
        _mixed_operator(n_active, active_list, model.delassus, work)
        operator = work.mixed_operator
        inv_diag = work.mixed_inv_diag
    else:
        operator = model.delassus[kind]
        inv_diag = work.inv_diag[kind]
    if pull_off > 0.0 or not exact_contacts(
        n_active, active_list, work.vfeet, work.target, operator, cf, inv_diag, work.lam, work.exact, kind
    ):
        gauss_seidel(
            n_active,
            active_list,
            contact_state,
            data.lam_warm,
            work.lam,
            work.vfeet,
            work.target,
            operator,
            inv_diag,
            cf,
            pull_off,
        )
    _remember_statuses(work.exact.last, n_active, active_list, work.lam, cf)
    _apply_impulses(n_active, active_list, dt, kind, x, v, model, contact_state, data.lam_warm, work)
    _project_positions(n_active, active_list, pull_off, x, v, model, n_modes, contact_state, work.lam)
    _record_contacts(t_now, n_active, active_list, pull_off, contact_state, work, rec.events, rec.event_count)
