"""The sampled-data term: what the continuous-time rows lose between control samples.

The CBF row ``dh/dt = a(u) >= -alpha(h)`` holds at the sample x_k, but the input is held for a
whole control period dt, and the plant does not move exactly as the filter's model says: h
follows a curve, not the tangent (the second-order term of a kinematic plant), lags behind the
command (an actuated plant's servos and inertia), or feels forces recomputed between physics
steps (the needle). Over the period, at a fraction tau in (0, 1],

    h(tau) = h_k + tau dt a_k - l(tau).

A row held on the boundary wins back only alpha(D) per unit time of a deficit D below it, so
the losses add up: D' = l / dt - alpha(D), and h settles at -D (l / (gamma dt) for a linear
alpha: with l = 1e-6 per 2 ms step and gamma = 1, 5e-4 below 0).

:class:`SampledDataTerm` follows that deficit online from what each period actually lost (at
the next sample, or at every physics substep when the loop reports them), keeps its largest
recent value D* (forgotten with a time constant ``memory_s``), and gives each row the margin
``safety * D*``: the rows keep h >= safety D* at the samples, so the losses of the coming
periods, if they are no larger than those seen, leave h >= 0 at and between the samples. A
period whose end state is not where the held input could have taken it (a new run, a state set
by hand) teaches nothing. What it cannot promise: a loss larger than any seen so far (the first
time a lagging plant is braked hard), which it learns from the next time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mjcbf.exceptions import ModelError

#: The factor on the largest recent deficit
SAFETY = 2.0
#: [s] the time constant with which the largest deficit is forgotten
MEMORY_S = 2.0
#: The curvature bound grows at most this factor per period, from at least CURVATURE_FLOOR
#: [barrier units per state unit^2]
CURVATURE_GROWTH = 2.0
CURVATURE_FLOOR = 0.5
#: A period whose input was this many times faster than the nominal's teaches nothing
RUNAWAY = 3.0
#: A row more than this many periods' loss from its boundary gets no compensation (and
#: twice as many: none at all)
REACH_STEPS = 50.0
#: The factor on the first-order share of a servo's lag: a position servo with velocity
#: feed-forward, braked hard, overshoots its lag by about its size again (measured on the UR
#: arm at 18 rad/s: factor 2 left h at -1.1e-4, 4 at +1.3e-4)
LAG_FACTOR = 4.0
#: A period that moved the state more than this many times its prediction (or the last
#: period's motion) is a jump
JUMP_FACTOR = 4.0


class SampledDataTerm:
    """The margin (k,) [barrier units] each row keeps at the samples, learned online.

    Args:
        n_rows: k, the number of barrier rows.
        control_dt: The control period dt [s], > 0.
        negated_alpha: h (k,) -> -alpha(h) (k,), the filter's class-K function [units/s].
        safety: The factor on the largest recent deficit; default :data:`SAFETY`.
        memory_s: The time constant of forgetting [s]; default :data:`MEMORY_S`.
        shared: Row ranges [start, stop) whose rows share what is learned (slots that
            different obstacles fill from step to step); default none.

    Attributes:
        margin (numpy.ndarray): The margin of each row now (k,) [barrier units].
        largest (float): The largest margin any row has had so far [barrier units].
        observed_steps (int): The periods learned from.
    """

    def __init__(
        self,
        n_rows: int,
        control_dt: float,
        negated_alpha: Callable[[Any], Any],
        safety: float = SAFETY,
        memory_s: float = MEMORY_S,
        shared: Sequence[tuple[int, int]] = (),
    ) -> None:
        if not (control_dt > 0 and math.isfinite(control_dt)):
            raise ValueError(f"control_dt must be a finite number > 0 [s], got {control_dt}")
        self.dt = float(control_dt)
        self.negated_alpha = negated_alpha
        self.safety = float(safety)
        self.decay = math.exp(-self.dt / memory_s)
        self.k = int(n_rows)
        self.shared = [(a, b) for a, b in shared if b > a]
        self.largest = 0.0
        self.observed_steps = 0
        self.speed2 = 0.0  # |xdot|^2 of the period held
        self.nominal_speed2 = 0.0  # |xdot|^2 the nominal asked for in it
        self._zeros = np.zeros(self.k)
        self._zeros.flags.writeable = False
        self.reset()

    @classmethod
    def for_filter(cls, flt: Any, control_dt: float | None) -> SampledDataTerm | None:
        """The term of a :class:`~mjcbf.SafetyFilter` (None without ``control_dt``); the rows
        of barriers whose rows are reassigned slots share what is learned."""
        if control_dt is None:
            return None
        ends = np.cumsum([0, *(b.n_rows for b in flt.barriers)]).tolist()
        shared = [
            (ends[i], ends[i + 1])
            for i, b in enumerate(flt.barriers)
            if getattr(b, "rows_reassigned", False)
        ]
        try:
            return cls(flt.n_rows, float(control_dt), flt._negated_alpha, shared=shared)
        except (TypeError, ValueError) as exc:
            raise ModelError(str(exc)) from None

    def margins_at(self, flt: Any, x: np.ndarray, h: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """The sample (x, h) the filter ``flt`` is answering: learn from the period that
        ended here, then every row's margin (k,): its own ``sample_margin`` where set, else
        the learned one."""
        self.at_sample(x, h)
        auto = self.margin_now(grad, flt.system.pending_motion())
        if flt._sampled_all:
            return flt._margin + auto if flt._has_margin else auto
        return flt._margin + auto * flt._sampled_rows

    def describe(self) -> dict:
        """The control period [s], the largest margin used [barrier units], the periods
        learned from (for metrics.json)."""
        return {"control_dt": self.dt, "margin_max": self.largest,
                "observed_steps": self.observed_steps}  # fmt: skip

    def raise_for(self, flt: Any, v: np.ndarray, h: np.ndarray) -> np.ndarray:
        """The filter's rows' compensation (k,) for the coming period at a bound on the
        state's speed: that of the nominal v, no faster than the input bounds allow (the
        answer's own speed would feed back: a raised row asks for a faster input); zero on
        rows with a ``sample_margin`` of their own."""
        sys = flt.system
        xdot = v if sys.identity_input or flt._g_last is None else flt._g_last @ v
        self.nominal_speed2 = min(sum(c * c for c in xdot.tolist()), flt._box_speed2)
        c = self.compensation(self.nominal_speed2, h)
        return c if flt._sampled_all else c * flt._sampled_rows

    def answered(
        self, flt: Any, x: np.ndarray, h: np.ndarray, A: np.ndarray, u: np.ndarray
    ) -> None:
        """The filter answered u at x: record the rows' rates L_g h u + L_f h and the
        state's rate f + g u over the period it is held."""
        sys = flt.system
        rate = A @ u
        xdot = u if sys.identity_input or flt._g_last is None else flt._g_last @ u
        if not sys.driftless:
            xdot = xdot + sys.drift(x)
            rate += flt._lfh
        self.record(x, h, rate, xdot)

    def reset(self) -> None:
        """Forget everything (a new run)."""
        k = self.k
        # plain floats per row: the rows are few, and numpy's per-call cost (~1 us) would
        # dominate (every list (k,))
        self._deficit = [0.0] * k  # D, the deficit now
        self._held = [0.0] * k  # D*, its largest recent value
        self._curvature = [0.0] * k  # the curvature bound L [units / state unit^2]
        self._compensation = [0.0] * k  # the rate c_k the rows were raised by
        self._h = [0.0] * k  # h_k of the last answered sample (unused rows: nan)
        self._a = [0.0] * k  # its rows' rates dh/dt under the input chosen
        self.margin = self._zeros  # (k,) the learned margins as an array
        self._x: list[float] = []  # the sample's state, and its rate under the input chosen
        self._xdot: list[float] = []
        self._last_move = 0.0  # |x_k - x_{k-1}| of the last period learned from
        self._pending = False  # a sample answered, its period not yet learned from
        self.largest = 0.0
        self.observed_steps = 0

    @property
    def curvature(self) -> np.ndarray:
        """Each row's curvature bound L (k,) [barrier units per state unit^2]."""
        return np.array(self._curvature)

    # --- the filter's side ---------------------------------------------------------------
    def record(self, x: np.ndarray, h: np.ndarray, rate: np.ndarray, xdot: np.ndarray) -> None:
        """The sample the filter just answered: state x (n,), values h (k,), the rows' rates
        dh/dt = a (k,) and the state's rate xdot (n,) under the input chosen (held for the
        coming period)."""
        self._x = x.tolist()
        self._xdot = xdot.tolist()
        self.speed2 = sum(v * v for v in self._xdot)
        self._h = h.tolist()
        self._a = rate.tolist()
        self._pending = True

    def compensation(self, speed2: float, h: np.ndarray) -> np.ndarray:
        """The rate c (k,) [units/s] each row's bound is raised by for the coming period.

        At a bound ``speed2`` on |xdot|^2 over it, the second-order term of a zero-order hold
        loses l = 1/2 dt^2 L |xdot|^2 per period (L: the rows' curvature learned so far);
        ``c = safety l / dt`` makes h_{k+1} >= h_k - dt alpha(h_k), the discrete-time
        condition, for a row near its boundary. A row whose value h (k,) is more than
        :data:`REACH_STEPS` periods' loss away cannot reach 0 in the coming period, and the
        term is faded out over the next as many (a kink where two eigenvalues cross reads as
        a large curvature, which must not burden rows far from their boundary)."""
        scale = 0.5 * self.dt * self.safety * speed2
        reach = REACH_STEPS * self.dt
        out = self._compensation
        any_c = False
        for i, (curv, hi) in enumerate(zip(self._curvature, h.tolist(), strict=True)):
            c = curv * scale
            if c > 0.0:
                fade = 2.0 - hi / (reach * c)  # (h = +inf: -inf, faded out)
                c = 0.0 if not fade > 0.0 else (c if fade >= 1.0 else c * fade)
                any_c = any_c or c > 0.0
            out[i] = c
        return np.array(out) if any_c else self._zeros

    def at_sample(self, x: np.ndarray, h: np.ndarray) -> None:
        """The next sample, (x, h): learn from the period that ended here, unless the loop
        already reported its substeps (:meth:`over_period`)."""
        if self._pending and self._teaches(x):
            h_end = h.tolist()
            dt = self.dt
            loss = [hk + dt * ak - he for hk, ak, he in zip(self._h, self._a, h_end, strict=True)]
            self._learn_curvature(loss)  # the plant is the model (a kinematic one's hold)
            self._learn_deficit(loss)

    def margin_now(self, grad: np.ndarray, pending: np.ndarray | None) -> np.ndarray:
        """The rows' margins at this sample (k,): the learned one, and where the plant still
        owes a motion (``pending`` (n,), a servo's lag), what that motion would take from h
        at first order, ``max(0, -dh/dx pending)``, times :data:`LAG_FACTOR`."""
        if pending is None:
            return self.margin
        owed = grad @ pending
        np.multiply(owed, -LAG_FACTOR, out=owed)
        np.maximum(owed, 0.0, out=owed)
        owed += self.margin
        self.largest = max(self.largest, float(owed.max(initial=0.0)))
        return owed

    # --- the loop's side -----------------------------------------------------------------
    def over_period(self, x_end: np.ndarray, h_sub: np.ndarray, tau: np.ndarray) -> None:
        """Learn from the period just held: the rows' values h_sub (s, k) at the fractions tau
        (s,) of it (the last one the period's end, state x_end), from the physics substeps of
        an actuated or a simulated plant."""
        if not (self._pending and self._teaches(x_end)):
            return
        # each row's loss l = h_k + tau dt a_k - h(tau) at its worst fraction
        with np.errstate(invalid="ignore"):  # (unused rows: inf - inf, NaN: no loss)
            pred = np.add.outer(tau * self.dt, np.zeros(self.k))
            pred *= np.array(self._a)
            pred += np.array(self._h)
            loss = np.fmax.reduce(pred - h_sub, axis=0, initial=-math.inf)
        self._learn_deficit(loss.tolist())

    def model_end(self) -> np.ndarray | None:
        """Where the filter's model would be at the end of the period held (x_k + dt xdot_k),
        for a plant seen between samples too (:meth:`learn_from_model`); None before the first
        answer."""
        if not self._x:
            return None
        return np.array(self._x) + self.dt * np.array(self._xdot)

    def learn_from_model(self, h_end: np.ndarray) -> None:
        """The rows' values h_end (k,) at :meth:`model_end`: the second-order term of the
        model's own hold, apart from what the plant adds to it (lag, forces)."""
        dt = self.dt
        ends = h_end.tolist()
        self._learn_curvature(
            [hk + dt * ak - he for hk, ak, he in zip(self._h, self._a, ends, strict=True)]
        )

    # --- learning ------------------------------------------------------------------------
    def _teaches(self, x_end: np.ndarray) -> bool:
        """Whether the period that ended at x_end can be learned from (consumes it)."""
        self._pending = False
        end = x_end.tolist()
        if len(end) != len(self._x):
            return False
        dt, moved2, off2 = self.dt, 0.0, 0.0
        for e, x0, xd in zip(end, self._x, self._xdot, strict=True):
            moved2 += (e - x0) * (e - x0)
            off2 += (e - x0 - dt * xd) * (e - x0 - dt * xd)
        moved = math.sqrt(moved2)
        predicted = math.sqrt(self.speed2) * dt
        if not math.sqrt(off2) <= JUMP_FACTOR * max(predicted, self._last_move):
            self._forget()  # a jump (a state set by hand): nothing to learn
            return False
        self._last_move = moved
        if self.speed2 > RUNAWAY * RUNAWAY * self.nominal_speed2 + 1e-300:
            # the filter itself moved far faster than the nominal asked (a row pushing out):
            # what such a period lost is no measure of the coming ones, and learning from it
            # would raise the rows further
            self._forget()
            return False
        return True

    def _learn_curvature(self, loss: list[float]) -> None:
        """The curvature bound from a period's loss under the model's exact hold,
        l = 1/2 dt^2 xdot^T H xdot. A smooth row's curvature changes little from one period
        to the next; a kink (two eigenvalues crossing) reads as a huge one for a period or
        two: its growth is capped (:data:`CURVATURE_GROWTH`)."""
        if self.speed2 <= 0.0:
            return
        per = 2.0 / (self.dt * self.dt * self.speed2)
        decay, curv = self.decay, self._curvature
        for i, lo in enumerate(loss):
            # (NaN or inf: a row unused at one end of the period, no loss)
            seen = lo * per if 0.0 < lo < 1e300 else 0.0
            seen = min(seen, CURVATURE_GROWTH * curv[i] + CURVATURE_FLOOR)
            curv[i] = max(curv[i] * decay, seen)
        for a, b in self.shared:  # slots: what one learned holds for all
            curv[a:b] = [max(curv[a:b])] * (b - a)

    def _learn_deficit(self, loss: list[float]) -> None:
        """D' = (l - c dt) / dt - alpha(D): what the compensation c left of the loss adds to
        the deficit D, and the row wins back alpha(D) per second of it; D* the largest recent
        D, the margin ``safety D*``."""
        dt, decay, neg_alpha = self.dt, self.decay, self.negated_alpha
        d, held = self._deficit, self._held
        for i, (lo, c) in enumerate(zip(loss, self._compensation, strict=True)):
            if lo < 1e300:  # (NaN or inf: a row unused at one end of the period)
                di = d[i] + max(lo - c * dt, -1e300) + dt * neg_alpha(d[i])
                d[i] = di if di > 0.0 else 0.0
            held[i] = max(held[i] * decay, d[i])
        for a, b in self.shared:
            held[a:b] = [max(held[a:b])] * (b - a)
        top = max(held, default=0.0)
        self.margin = np.multiply(held, self.safety) if top > 0.0 else self._zeros
        self.largest = max(self.largest, self.safety * top)
        self.observed_steps += 1

    def _forget(self) -> None:
        held = self._held
        for i in range(self.k):
            held[i] *= self.decay
        top = max(held, default=0.0)
        self.margin = np.multiply(held, self.safety) if top > 0.0 else self._zeros
