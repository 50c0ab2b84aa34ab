"""The recognizer of the extended modes: several predictions per frame, tempo grid, calibrated scores, reject.

:class:`ExtendedRecognizer` is an :class:`~dmp_recognition.recognition.recognizer.OnlineRecognizer` (same
``start`` / ``update`` / ``stop`` streaming interface, same :class:`RecognitionState`, usable by
:func:`~dmp_recognition.recognition.recognizer.recognize_trial` and the episode runner) whose rollout policy may
return L predictions per hypothesis and tempo maturing at the same frame (shape (L, H, S, D)). It keeps the
accumulated score of every (hypothesis, tempo); a hypothesis' score is the minimum over its tempos (profile
likelihood over the tempo grid). Signals are ``softmax(-score)``; with a calibrated error model they are
posterior probabilities and the threshold is a posterior odds ratio.

Reject option (``reject_threshold`` finite): the goodness of fit of the best hypothesis, the squared
residual per axis in units of the noise model's variance (chi^2 per degree of freedom, ~1 for a known
behaviour) averaged over the recent frames (exponential moving average with a time constant of
``reject_window`` frames), is judged once that hypothesis has ``reject_min_predictions`` scored
predictions. When it exceeds ``reject_threshold`` the episode is rejected ("no known action":
``state.rejected``, no decision follows);
while the reject option is on, a decision also needs the fit to be known and within the threshold. With
``retract`` the fit is still judged after the decision, and a poor fit then sets ``state.rejected`` too.
With ``score_horizon`` below the rollout horizon, only the short leads are scored and the longer leads feed
only the fit statistic (decide with short-horizon scores, gate with a long-horizon fit).

Onset prior (``onset_prior`` given): every hypothesis starts with ``onset_prior_weight`` times the prior cost of
the onset position (:mod:`~dmp_recognition.recognition.onset_prior`), the ``p(x0 | b, o)`` factor of a generative
score that the paper leaves out.

Rest check (``rest_check`` given): :meth:`ExtendedRecognizer.finish`, called when the motion has ended, compares
the rest position with every hypothesis' demonstrated rest point (:mod:`~dmp_recognition.recognition.rest_check`);
above the check's threshold the episode ends rejected (``state.rejected``, ``state.reject_reason == "rest"``),
also after a decision (a retraction).
"""

from __future__ import annotations

import math

import numpy as np

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.error_models import ErrorModel, EuclideanError
from dmp_recognition.recognition.likelihood import normalise_prediction
from dmp_recognition.recognition.onset_prior import as_onset_prior
from dmp_recognition.recognition.recognizer import (
    OnlineRecognizer,
    RecognitionState,
    RecognizerInputError,
    signal_ratio,
)
from dmp_recognition.recognition.rest_check import as_rest_check
from dmp_recognition.recognition.rollout_policies import RolloutPolicy
from dmp_recognition.recognition.signals import recognition_signals, top_two
from dmp_recognition.recognition.tempo import estimate_tempo

TEMPO_POOLINGS = ("hypothesis", "shared")
DEFAULT_REJECT_MIN_PREDICTIONS = 20  # scored predictions of the best hypothesis before its fit is judged
DEFAULT_REJECT_WINDOW = 10.0  # frames: time constant of the fit statistic's moving average


class CausalVelocity(pp.CausalVelocityEstimator):
    """:class:`~dmp_recognition.preprocessing.CausalVelocityEstimator` (degree 2) in closed form.

    Same frames (the same ring buffer: it is inherited), same least-squares polynomial and same degree fallback
    (a straight line below 4 frames); the linear coefficient is computed from the normal equations in scaled
    time (tau = t / |t_oldest|, so tau is in [-1, 0]) instead of an SVD per frame: equal to
    ``numpy.linalg.lstsq`` to ~1e-12 relative (test/test_modes_fastpath.py), ~5 us instead of ~21 us per frame.

    Parameters
    ----------
    window : int, optional (default: 5)
        Most recent valid frames used.
    """

    def __init__(self, window: int = pp.VELOCITY_WINDOW_FRAMES) -> None:
        super().__init__(window=int(window), degree=2)

    def velocity(self) -> np.ndarray | None:
        """Velocity (m/s) at the newest frame, or None with fewer than two frames."""
        n = len(self._t)
        if n < 2:
            return None
        t_last = self._t[-1]
        scale = t_last - self._t[0]
        tau = [(t - t_last) / scale for t in self._t]
        if n >= 4:  # quadratic: middle row of the inverse normal matrix [[S4, S3, S2], [S3, S2, S1], [S2, S1, S0]]
            s1 = sum(tau)
            t2 = [a * a for a in tau]
            s2 = sum(t2)
            s3 = sum(a * b for a, b in zip(t2, tau))
            s4 = sum(a * a for a in t2)
            s0 = float(n)
            c10 = -(s3 * s0 - s1 * s2)
            c11 = s4 * s0 - s2 * s2
            c12 = -(s4 * s1 - s3 * s2)
            det = s4 * (s2 * s0 - s1 * s1) + s3 * c10 + s2 * (s3 * s1 - s2 * s2)
            w = [(c10 * b + c11 * a + c12) / det for a, b in zip(tau, t2)]
        else:  # straight line
            mean = sum(tau) / n
            den = sum((a - mean) ** 2 for a in tau)
            w = [(a - mean) / den for a in tau]
        return np.dot(w, self._x) / scale


class ExtendedRecognizer(OnlineRecognizer):
    """Online recognizer for the modes of :mod:`~dmp_recognition.recognition.modes`.

    Parameters
    ----------
    library : BehaviourLibrary
    threshold : float, optional (default: 1.9)
        Ratio of the highest to the second signal that decides (posterior odds with a calibrated model).
    rollout_policy : RolloutPolicy, optional
        Default :class:`~dmp_recognition.recognition.reanchored.ReanchoredRollout` (H = 10).
    error_model : ErrorModel, optional
        Default :class:`~dmp_recognition.recognition.error_models.EuclideanError`. An error model with a
        ``cost_grid`` method (:class:`~dmp_recognition.recognition.likelihood.CalibratedError`) is given whole
        (L, H, S, D) blocks and is needed for the fit statistic and the reject option.
    rate_hz : float, optional (default: 30)
    reject_threshold : float, optional (default: inf = no reject option)
        Largest acceptable chi^2 per degree of freedom of the best hypothesis.
    reject_min_predictions : int, optional (default: 20)
        Scored predictions of the best hypothesis before its fit is judged.
    reject_window : float, optional (default: 10)
        Time constant of the moving average of the fit statistic, frames.
    score_horizon : int, optional (default: None = every lead the rollout policy returns)
        Largest lead (frames) whose predictions are scored. With a rollout horizon above it, the longer leads
        only feed the fit statistic: decide with short-horizon scores, gate with a long-horizon fit.
    fit_min_lead : int, optional (default: 1)
        Smallest lead (frames) whose predictions feed the fit statistic.
    retract : bool, optional (default: False)
        Keep judging the fit after a decision: when it then exceeds ``reject_threshold``, ``state.rejected``
        becomes True while ``state.decision`` stays (the decision is retracted; a robot may abort its reaction).
    onset_prior : OnsetPrior or path, optional (default: None = no prior)
        Where each behaviour starts relative to its object (:class:`~dmp_recognition.recognition.onset_prior.
        OnsetPrior`); must cover the library's behaviours.
    onset_prior_weight : float, optional (default: 1.0)
        Scale of the prior cost (nats) added to each hypothesis' score at onset; 0 switches the prior off.
    tempo_pooling : {"hypothesis", "shared"}, optional (default: "hypothesis")
        With a tempo grid: each hypothesis scored at its own best tempo, or all at the tempo of the best
        (hypothesis, tempo) pair.
    rest_check : RestCheck or path, optional (default: None = no check)
        Demonstrated rest points and threshold (:class:`~dmp_recognition.recognition.rest_check.RestCheck`, with
        a finite threshold); must cover the library's behaviours.
    """

    def __init__(
        self,
        library,
        threshold: float = 1.9,
        rollout_policy: RolloutPolicy | None = None,
        error_model: ErrorModel | None = None,
        rate_hz: float = 30.0,
        reject_threshold: float = math.inf,
        reject_min_predictions: int = DEFAULT_REJECT_MIN_PREDICTIONS,
        reject_window: float = DEFAULT_REJECT_WINDOW,
        score_horizon: int | None = None,
        fit_min_lead: int = 1,
        retract: bool = False,
        onset_prior=None,
        onset_prior_weight: float = 1.0,
        rest_check=None,
        tempo_pooling: str = "hypothesis",
        score_scale: float = 1.0,
        velocity_window: int = pp.VELOCITY_WINDOW_FRAMES,
    ) -> None:
        if rollout_policy is None:
            from dmp_recognition.recognition.reanchored import ReanchoredRollout

            rollout_policy = ReanchoredRollout(dt=1.0 / rate_hz)
        super().__init__(
            library,
            threshold=threshold,
            rollout_policy=rollout_policy,
            error_model=error_model,
            rate_hz=rate_hz,
            score_scale=score_scale,
            velocity_window=velocity_window,
        )
        if not reject_threshold > 0:
            raise RecognizerInputError(f"reject_threshold must be > 0 (chi^2 per dof), got {reject_threshold}")
        if math.isfinite(reject_threshold) and not hasattr(self.error_model, "cost_grid"):
            raise RecognizerInputError("the reject option needs a calibrated error model (mode 'calibrated')")
        if int(reject_min_predictions) < 1:
            raise RecognizerInputError("reject_min_predictions must be >= 1")
        self.reject_threshold = float(reject_threshold)
        self.reject_min_predictions = int(reject_min_predictions)
        if not reject_window >= 1:
            raise RecognizerInputError(f"reject_window must be >= 1 frame, got {reject_window}")
        self._alpha = 1.0 / float(reject_window)
        if score_horizon is not None and int(score_horizon) < 1:
            raise RecognizerInputError(f"score_horizon must be >= 1 frame, got {score_horizon}")
        if int(fit_min_lead) < 1:
            raise RecognizerInputError(f"fit_min_lead must be >= 1 frame, got {fit_min_lead}")
        self.score_horizon = None if score_horizon is None else int(score_horizon)
        self.fit_min_lead = int(fit_min_lead)
        self.retract = bool(retract)
        self.onset_prior = as_onset_prior(onset_prior)
        if self.onset_prior is not None:
            self.onset_prior.check_library(library)
        w = float(onset_prior_weight)
        if not (w >= 0 and math.isfinite(w)):
            raise RecognizerInputError(f"onset_prior_weight must be a finite number >= 0, got {onset_prior_weight}")
        self.onset_prior_weight = w
        if tempo_pooling not in TEMPO_POOLINGS:
            raise RecognizerInputError(f"tempo_pooling must be one of {TEMPO_POOLINGS}, got {tempo_pooling!r}")
        self.tempo_pooling = tempo_pooling
        self.rest_check = as_rest_check(rest_check)
        if self.rest_check is not None:
            self.rest_check.check_library(library)
            if not math.isfinite(self.rest_check.threshold):
                raise RecognizerInputError(
                    "the rest check has no threshold: calibrate it (RestCheck.calibrate) "
                    "on known held-out demonstrations first"
                )

    # ------------------------------------------------------------------ episode
    def start(self, t0, hand_position, objects, hand_velocity) -> RecognitionState:
        self._comp = None
        super().start(t0, hand_position, objects, hand_velocity)
        H = len(self.labels)
        S = int(np.size(getattr(self.rollout_policy, "tempos", 1)))
        self._comp = comp = np.zeros((H, S))
        if self.onset_prior is not None and self.onset_prior_weight > 0:
            n = len(self.object_names)
            prior = self.onset_prior.cost(
                np.asarray(hand_position, float), self.goals, [b for b, _ in self.labels], (np.arange(H) % n).tolist()
            )
            comp += self.onset_prior_weight * prior[:, None]
            self._errors = self._pool()
        self._z2ew = np.zeros((H, S))
        self._z2n = np.zeros((H, S))
        self._rejected = False
        self._reason = ""
        self._rest_misfit = math.nan
        self._x_last = np.asarray(hand_position, dtype=float).copy()
        self._fit = math.nan
        self._velocity = CausalVelocity(self._velocity.window)
        self._velocity.push(float(t0), np.asarray(hand_position, dtype=float))
        if hasattr(self.error_model, "bind_episode"):
            n = len(self.object_names)
            self.error_model.bind_episode(np.asarray(hand_position, float), self.goals, np.arange(H) % n)
        return self._state(float(t0))

    def _state(self, t: float, top: tuple | None = None) -> RecognitionState:
        best, e1, e2 = top if top is not None else top_two(self._errors)
        ratio = signal_ratio(e2 - e1)
        return RecognitionState(
            t=t,
            elapsed=t - self.t0,
            frames=self._frames,
            labels=self.labels,
            errors=self._errors.copy(),
            signals=recognition_signals(self._errors),
            best=best,
            ratio=ratio,
            decision=self._decision,
            skipped=self._skipped,
            rejected=bool(getattr(self, "_rejected", False)),
            fit=float(getattr(self, "_fit", math.nan)),
            reject_reason=getattr(self, "_reason", ""),
            rest_misfit=float(getattr(self, "_rest_misfit", math.nan)),
        )

    def _cost(self, pred: np.ndarray, x: np.ndarray, lead: np.ndarray) -> np.ndarray:
        if hasattr(self.error_model, "cost_grid"):
            return self.error_model.cost_grid(pred, x, lead)
        L, H, S, D = pred.shape
        flat_lead = np.broadcast_to(np.asarray(lead)[:, None, None], (L, H, S)).reshape(-1)
        return self.error_model.cost(pred.reshape(-1, D), x, flat_lead).reshape(L, H, S)

    def _frame_cost(self, t: float, x: np.ndarray, v) -> tuple[np.ndarray, np.ndarray] | None:
        """(cost (L, H, S), lead (L,)) of the predictions due at this frame (time s, position m, velocity m/s or
        None), or None; the Euclidean error straight from a policy that computes it (``predict_distances``)."""
        policy = self.rollout_policy
        if type(self.error_model) is EuclideanError and hasattr(policy, "predict_distances"):
            return policy.predict_distances(t, x, v)
        out = policy.predict(t, x, v)
        if out is None:
            return None
        if np.ndim(out[0]) != 4:
            out = normalise_prediction(out)
        pred, lead = out
        return self._cost(pred, x, lead), lead

    def reject_option(self) -> tuple[float, float]:
        """(``reject_threshold``, inf): the reject option on the fit statistic, no hold."""
        return self.reject_threshold, math.inf

    def update(self, t: float, hand_position) -> RecognitionState:
        """Add one observed frame (time s, hand position m; NaN = occluded) and return the new state."""
        frame = self._accept_frame(t, hand_position)
        if frame is None:
            return self._state(self._t_last)
        t, x = frame
        self._x_last = x
        self._velocity.push(t, x)
        v = self._velocity.velocity()
        out = self._frame_cost(t, x, v)
        if out is not None:
            cost, lead = out
            if self.score_horizon is not None:
                cost = cost[np.asarray(lead) <= self.score_horizon]
            comp = self._grid
            comp += self.score_scale * cost.sum(axis=0)
            z2 = getattr(self.error_model, "last_z2", None)
            if z2 is not None and self.fit_min_lead > 1:
                z2 = z2[np.asarray(lead) >= self.fit_min_lead]
            if z2 is not None and z2.shape[0]:
                mean = z2.mean(axis=0)
                self._z2ew = np.where(self._z2n == 0, mean, self._z2ew + self._alpha * (mean - self._z2ew))
                self._z2n += z2.shape[0]
            self._errors = self._pool()
        self._frames += 1
        top = best, e1, e2 = top_two(self._errors)
        if hasattr(self.error_model, "cost_grid"):
            s = int(np.argmin(self._grid[best]))
            n = self._z2n[best, s]
            self._fit = float(self._z2ew[best, s]) if n >= self.reject_min_predictions else math.nan
        reject_on = math.isfinite(self.reject_threshold)
        if self.retract and reject_on and self._decision is not None and self._fit > self.reject_threshold:
            self._rejected, self._reason = True, self._reason or "fit"
        if self._decision is None and not self._rejected:
            if reject_on and self._fit > self.reject_threshold:
                self._rejected, self._reason = True, "fit"
            elif (
                math.isfinite(self._log_threshold)
                and e2 - e1 > self._log_threshold
                and (not reject_on or math.isfinite(self._fit))
            ):
                self._decision = self._make_decision(best, e2 - e1, t)
        return self._state(t, top)

    def finish(self, t: float, hand_position=None) -> RecognitionState:
        """End of the motion at time ``t`` (s): run the rest check on the rest position ``hand_position`` (m; None
        or NaN: the last observed frame). Sets ``state.rest_misfit`` (m) and, above the check's threshold,
        ``state.rejected`` with ``reject_reason`` "rest" (a decision taken earlier stays in ``state.decision``:
        it is retracted). Without a rest check the state is returned unchanged."""
        if not self._active:
            raise RuntimeError("call start() before finish()")
        if self.rest_check is not None:
            x = self._x_last if hand_position is None else np.asarray(hand_position, dtype=float)
            if x.shape != (self.library.dim_,):
                raise RecognizerInputError(f"hand_position must have shape ({self.library.dim_},), got {x.shape}")
            if not np.all(np.isfinite(x)):
                x = self._x_last
            n = len(self.object_names)
            miss = self.rest_check.misfit(
                x, self.goals, [b for b, _ in self.labels], (np.arange(len(self.labels)) % n).tolist()
            )
            self._rest_misfit = float(miss.min())
            if self._rest_misfit > self.rest_check.threshold and not self._rejected:
                self._rejected, self._reason = True, "rest"
        return self._state(max(float(t), self._t_last) if math.isfinite(float(t)) else self._t_last)

    @property
    def _grid(self) -> np.ndarray:
        """Accumulated (hypothesis, tempo) scores of the episode, shape (H, S) (set by :meth:`start`)."""
        if self._comp is None:
            raise RuntimeError("call start() before update()")
        return self._comp

    def _pool(self) -> np.ndarray:
        """Scores of the hypotheses from their (hypothesis, tempo) scores: each hypothesis at its own best tempo
        (``tempo_pooling="hypothesis"``) or every hypothesis at the tempo of the best pair (``"shared"``: one
        tempo for the observed person, so the hypotheses are compared at the same speed)."""
        comp = self._grid
        if self.tempo_pooling == "shared" and comp.shape[1] > 1:
            s = int(np.unravel_index(np.argmin(comp), comp.shape)[1])
            return comp[:, s].copy()
        return comp.min(axis=1)

    def tempo_estimates(self) -> np.ndarray:
        """Estimated time-scale of every hypothesis (shape (H,); 1 without a tempo grid)."""
        tempos = getattr(self.rollout_policy, "tempos", None)
        if tempos is None or np.size(tempos) < 2:
            return np.ones(len(self.labels))
        return estimate_tempo(tempos, self._grid)
