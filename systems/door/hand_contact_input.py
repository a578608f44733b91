"""A user's hand: a unilateral spring-damper contact driven by a scheduled hand motion."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from powerassist.core.validation import in_range, positive
from powerassist.systems.ports import eval_scalar


@dataclass(frozen=True)
class HandStroke:
    """One push (``direction = +1``, opening) or pull (``-1``, closing) of the user.

    The hand meets the door at ``start`` (s), then moves ``stroke_deg`` with a minimum-jerk
    profile until ``end`` (s), and leaves.
    """

    start: float  # s
    end: float  # s
    direction: int  # +1 push (opens), -1 pull (closes)
    stroke_deg: float  # deg of door angle the hand travels

    def __post_init__(self):
        in_range(self.start, "HandStroke.start", 0.0, unit="s")
        in_range(self.end, "HandStroke.end", 0.0, unit="s")
        if not self.end > self.start >= 0:
            raise ValueError(
                f"HandStroke: need 0 <= start < end; got start={self.start}, end={self.end}"
            )
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise ValueError(
                f"HandStroke.direction must be +1 (push) or -1 (pull); got {self.direction!r}"
            )
        in_range(self.stroke_deg, "HandStroke.stroke_deg", 0.0, 180.0, lo_open=True, unit="deg")


@dataclass(frozen=True)
class HandParameters:
    """The hand's contact and its schedule (assumptions: a relaxed human arm)."""

    strokes: tuple[HandStroke, ...]
    lever: float = 0.6  # m from the hinge where the hand pushes  # assumption
    stiffness: float = 400.0  # N/m  # assumption: relaxed arm
    damping: float = 15.0  # N s/m  # assumption

    def __post_init__(self):
        positive(
            [self.lever, self.stiffness, self.damping],
            "HandParameters (lever, stiffness, damping)",
            3,
        )
        for a, b in zip(self.strokes, self.strokes[1:], strict=False):
            if b.start < a.end:
                raise ValueError(f"HandParameters: strokes overlap ({a} and {b})")


def minimum_jerk_polynomial(t):
    """``(10 t^3 - 15 t^4 + 6 t^5, 30 t^2 - 60 t^3 + 30 t^4)``: a kernel (numba via door_jit)."""
    return 10 * t**3 - 15 * t**4 + 6 * t**5, 30 * t**2 - 60 * t**3 + 30 * t**4


def minimum_jerk(tau):
    """Position ``10 t^3 - 15 t^4 + 6 t^5`` and velocity of the minimum-jerk profile, t in [0, 1]."""
    return minimum_jerk_polynomial(np.clip(tau, 0.0, 1.0))


# ---- kernels of the contact (numba via door_jit) ------------------------------------------
def stroke_active(t, start, end):
    """Whether a stroke from ``start`` to ``end`` (s) is on at time ``t``: ``start <= t < end``."""
    return start <= t < end


def active_stroke(t, starts, ends):
    """Index of the stroke that is on at ``t`` (:func:`stroke_active`), or -1."""
    for i in range(len(starts)):
        if stroke_active(t, starts[i], ends[i]):
            return i
    return -1


def hand_latch(active, latched, start_angle, door_angle):
    """The latch at a sample: ``(stroke index, hand start angle)``, set when a stroke begins."""
    if active >= 0 and latched != active:
        return active, door_angle
    return latched, start_angle


def hand_contact_entry(t, start_angle, start, end, direction, stroke, th, om, lever, k, c):
    """``(external torque N m, hand force N)`` of a latched stroke at time ``t`` (s).

    ``stroke`` in rad; ``k`` (N/m), ``c`` (N s/m); the hand pushes only (see HandContactInput).
    """
    dur = end - start
    p, dp = minimum_jerk_polynomial(min(max((t - start) / dur, 0.0), 1.0))
    th_h = start_angle + direction * stroke * p
    om_h = direction * stroke * dp / dur
    delta = direction * (th_h - th) * lever
    if delta <= 0:
        return 0.0, 0.0
    F = max(0.0, k * delta + c * direction * (om_h - om) * lever)
    return direction * F * lever, F


class HandContactInput(LeafSystem):
    """The user input of thesis Figs. 4.8 and 4.11 as a unilateral contact.

    During a stroke the hand follows ``theta_h(t) = theta_start + d stroke p((t - t0)/(t1 - t0))``
    (``p`` minimum jerk), starting where it meets the door. The contact pushes only:
    ``F = max(0, k delta + c d (omega_h - omega) r)`` with penetration
    ``delta = d (theta_h - theta) r``; a door that runs ahead of the hand loses contact.

    Ports
    -----
    Input ``door_angle`` (rad), ``door_velocity`` (rad/s).
    Output ``external_torque`` (N m), ``hand_force`` (N, >= 0), ``hand_contact`` (1 in contact,
    0 not), ``hand_stroke_active`` (1 during a stroke).
    """

    def __init__(self, params: HandParameters, sample_period: float = 1e-3):
        super().__init__()
        self._p = params
        self._angle = self.DeclareVectorInputPort("door_angle", 1)
        self._velocity = self.DeclareVectorInputPort("door_velocity", 1)
        # (index of the latched stroke or -1, hand start angle)
        self._latch = self.DeclareDiscreteState(BasicVector([-1.0, 0.0]))
        self._starts = tuple(float(st.start) for st in params.strokes)
        self._ends = tuple(float(st.end) for st in params.strokes)
        # per stroke: the arguments of hand_contact_entry that do not change (stroke in rad)
        self._strokes = tuple(
            (st.start, st.end, st.direction, np.radians(st.stroke_deg)) for st in params.strokes
        )
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "external_torque", 1, lambda c, o: o.SetAtIndex(0, self._contact(c)[0])
        )
        self.DeclareVectorOutputPort(
            "hand_force", 1, lambda c, o: o.SetAtIndex(0, self._contact(c)[1])
        )
        self.DeclareVectorOutputPort(
            "hand_contact", 1, lambda c, o: o.SetAtIndex(0, float(self._contact(c)[1] > 0))
        )
        self.DeclareVectorOutputPort(
            "hand_stroke_active",
            1,
            lambda c, o: o.SetAtIndex(0, float(self._active(c.get_time()) >= 0)),
        )

    def _active(self, t: float) -> int:
        return active_stroke(t, self._starts, self._ends)

    def _update(self, context, discrete_state):
        i = self._active(context.get_time())
        latch = context.get_discrete_state(self._latch)
        latched, th0 = latch.GetAtIndex(0), latch.GetAtIndex(1)
        th = eval_scalar(self, self._angle, context)
        new = hand_latch(i, int(latched), th0, th)
        if new[0] != int(latched):
            discrete_state.get_mutable_vector(self._latch).SetFromVector([float(new[0]), new[1]])
        return EventStatus.Succeeded()

    def _contact(self, context):
        t = context.get_time()
        i = self._active(t)
        if i < 0:
            return 0.0, 0.0
        latch = context.get_discrete_state(self._latch)
        if int(latch.GetAtIndex(0)) != i:
            return 0.0, 0.0
        start, end, direction, stroke = self._strokes[i]
        th = eval_scalar(self, self._angle, context)
        om = eval_scalar(self, self._velocity, context)
        p = self._p
        return hand_contact_entry(
            t, latch.GetAtIndex(1), start, end, direction, stroke, th, om,
            p.lever, p.stiffness, p.damping,
        )  # fmt: skip


def default_hand_schedule(apparatus: str) -> HandParameters:
    """The user inputs of thesis Figs. 4.8 (low: open three times, close twice) and 4.11 (high).

    Timing follows Sec. 4.2.1: push 0.3-2.0 s, no contact 2.0-2.7 s, pull 2.7-4.0 s, and so on.
    """
    strokes = []
    t = 0.3
    n = 5 if apparatus == "low" else 4
    for k in range(n):
        d = 1 if k % 2 == 0 else -1
        # the low-friction door coasts far after a push: shorter strokes keep it in its range
        strokes.append(
            HandStroke(t, t + 1.7 if d > 0 else t + 1.3, d, 15.0 if apparatus == "low" else 25.0)
        )
        t = strokes[-1].end + 0.7
    return HandParameters(tuple(strokes))
