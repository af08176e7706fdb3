"""LQR about hover (MODEL_AND_CONTROL.md §10.2): a discrete infinite-horizon regulator on MuJoCo's own
linearisation of the vehicle (``MujocoPlant.linearize``, mjd_transitionFD), with trajectory feed-forward.

Design, for the control period dt of every reset (at construction: the design plant's default period, 2 ms on
mjquad's 1 ms step, the physics step where that is 2 ms or longer; one design per period, kept): (Ad, Bd) over one zero-order hold of dt at hover, input the
body wrench W (through the mixer's inverse), state the 12 paper states plus the four actuator states of the
motor lag when the MJCF has one; K = (R + Bd' P Bd)^-1 Bd' P Ad with P from the discrete algebraic Riccati
equation (scipy.linalg.solve_discrete_are). Weights (Bryson's rule, one number per state or rotor):
Q = diag(1 / dx_max^2) with dx_max = :data:`DEFAULT_STATE_SCALE`, and R = A^-T diag(1 / (rho w_h)^2) A^-1: a
rotor command moving by rho = 30 % of its hover value costs as much as a state at its scale (a body wrench's
moment actuators, which hover at 0: 30 % of half their ctrlrange, ``QuadParams.command_scale``). On a model
with MuJoCo's RK4 integrator, which mjd_transitionFD refuses, the design uses the analytic model of the same
parameters (``AnalyticPlant.linearize``, the exact §2.3 model that RK4 integrates); on a model whose actuators
have a delay (MuJoCo's ``delay``, which mjd_transitionFD refuses too), the same model without it (the dead
time is not in the design: :func:`mjquad.vehicle.hover_model.without_delays`). With the
position loop off (the paper's attitude steps) a second gain is designed on the same model without x, x', y,
y' (hover is translation invariant, so that is an exact subsystem).

Law, per vehicle: dx = X - X_d, with X_d the reference's position, velocity, yaw and yaw rate and, on
trajectories, the attitude its acceleration needs (thrust-vector inversion, rates 0), else the reference's
phi, theta and their rates; the x, y parts of dx are rotated into the heading frame (hover is yaw invariant:
this is the hover linearisation at the measured heading); the actuator states are predicted from the applied
commands through the plant's own first-order lag (``observe``; exact for the nominal motor). Then
W = W_ff - K dx with W_ff = [m (g + z_d''), 0, 0, 0], and the thrust is divided by max(cos phi cos theta,
min_cos) so that its vertical share holds the altitude when tilted (the one nonlinear correction).
Neglected: everything the hover linearisation does not see (large-angle kinematics, the pitch-yaw coupling
of a 1 rad roll hold, rotor gyroscopics at other speeds), and the reference's jerk.

Implementation: the law's elementwise part is one compiled kernel (:func:`_error`); the gain product (einsum),
the feed-forward's matmul and the state's cosines and sines are numpy's own calls (the thrust-vector inversion is
the compiled attitude_command, as before), so the law is its plain numpy formulas
bit for bit (tests/test_fast_laws.py; mjquad.controllers.se3 says why the sums stay numpy's).
"""
from __future__ import annotations

import numba
import numpy as np
from scipy.linalg import solve_discrete_are

from mjquad.controllers.contract import Applied, Command, default_substeps, own_command
from mjquad.controllers.direct import DirectController, check_positive
from mjquad.controllers.position import attitude_command
from mjquad.errors import InputError
from mjquad.vehicle import state as S
from mjquad.vehicle.hover_model import analytic_model, design_model
from mjquad.vehicle.mixer import Mixer

#: Bryson scales of the 12 paper states (rad, rad/s, m, m/s), in the order of mjquad.vehicle.state.
DEFAULT_STATE_SCALE = (0.1, 1.0, 0.1, 1.0, 0.1, 1.0, 0.05, 0.5, 0.1, 0.5, 0.1, 0.5)
#: Bryson scale of each rotor command, as a fraction of its hover command.
DEFAULT_INPUT_FRACTION = 0.3
_FREE = ("x", "dx", "y", "dy")


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) of the discrete LQR: u = -K x minimises sum x'Qx + u'Ru for x+ = Ax + Bu."""
    P = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


@numba.njit(cache=True)
def _error(X, ref, loop, cos_psi, sin_psi, cos_tilt, mass, g, tilt_max, min_cos, dx, tilt, T_ff, W_ff, att):
    """The law's elementwise part for N vehicles (module docstring), into dx (N, 12), tilt (N,), T_ff (N,),
    W_ff (N, 4) and att (N, 2) [phi_d, theta_d]: X_d (the reference's channels, on trajectories the attitude
    of the thrust-vector inversion with rates 0), dx = X - X_d with its angles wrapped to (-pi, pi] and x, y
    rotated into the heading frame, max(cos phi cos theta, min_cos), m (g + z_d'') and [T_ff / tilt, 0, 0, 0].
    cos_psi, sin_psi, cos_tilt (N,): numpy's cos psi, sin psi and cos phi cos theta of X (the same numbers as
    the plain formulas' numpy calls: the trigonometry stays numpy's). Each number is the one operation of the
    plain numpy formulas on the same operands (no sum is reordered, no multiply-add fused)."""
    for n in range(X.shape[0]):
        for k in range(6):
            i = 2 * k                       # the channels' values and rates: the state's even and odd entries
            dx[n, i] = X[n, i] - ref[n, k, 0]
            dx[n, i + 1] = X[n, i + 1] - ref[n, k, 1]
        att[n, 0], att[n, 1] = ref[n, 0, 0], ref[n, 1, 0]
        if loop[n]:
            att[n, 0], att[n, 1] = attitude_command(ref[n, 4, 2], ref[n, 5, 2], ref[n, 3, 2], X[n, S.PSI], g,
                                                    tilt_max)
            dx[n, S.PHI], dx[n, S.THETA] = X[n, S.PHI] - att[n, 0], X[n, S.THETA] - att[n, 1]
            dx[n, S.DPHI], dx[n, S.DTHETA] = X[n, S.DPHI] - 0.0, X[n, S.DTHETA] - 0.0
        for i in (S.PHI, S.THETA, S.PSI):
            dx[n, i] = np.pi - np.mod(np.pi - dx[n, i], 2.0 * np.pi)         # state.wrap_angle
        c, s = cos_psi[n], sin_psi[n]
        for i, j in ((S.X, S.Y), (S.DX, S.DY)):                              # world -> heading frame
            a, b = dx[n, i], dx[n, j]
            dx[n, i], dx[n, j] = c * a + s * b, -s * a + c * b
        t = cos_tilt[n]
        tilt[n] = t if (t >= min_cos or t != t) else min_cos                 # np.maximum (NaN stays NaN)
        T_ff[n] = mass * (g + ref[n, 3, 2])
        W_ff[n, 0], W_ff[n, 1], W_ff[n, 2], W_ff[n, 3] = T_ff[n] / tilt[n], 0.0, 0.0, 0.0


class LQRController(DirectController):
    """LQR about hover through the public controller contract (module docstring).

    params: vehicle (its MJCF, ``params.source``, is linearised with MuJoCo; without a file the analytic
    model of params is).  state_scale: (12,) Bryson scales of the paper states.  input_fraction: Bryson scale
    of a rotor command as a fraction of its hover command.  ideal: design for ideal motors (no lag states)
    even when the MJCF has a lag.  plant: a plant to linearise instead (anything with ``linearize`` and
    ``timestep``, one vehicle).  tilt_max, min_cos: DirectController.
    """

    name = "lqr"

    def __init__(self, params, *, state_scale=DEFAULT_STATE_SCALE, input_fraction: float = DEFAULT_INPUT_FRACTION,
                 ideal: bool = False, plant=None, tilt_max: float = 0.5, min_cos: float = 0.2):
        self.state_scale = check_positive(self.name, "state_scale", state_scale, S.SIZE)
        self.input_fraction = float(check_positive(self.name, "input_fraction", input_fraction, 1)[0])
        self.ideal = bool(ideal) or params.motor_tau == 0.0
        self._plant = plant
        self._mixer = Mixer(params)
        self._designs: dict[float, tuple] = {}
        super().__init__(params, tilt_max=tilt_max, min_cos=min_cos)

    # --- design --------------------------------------------------------------------------------------
    def _design_plant(self):
        """What the design linearises: the plant given, else the vehicle of params.source
        (:func:`mjquad.vehicle.hover_model.design_model`: MuJoCo's linearisation of the file, or its analytic
        model on RK4; None without a file: then the analytic model of params, made for each control period)."""
        if self._plant is None:
            self._plant = design_model(self.params, ideal=self.ideal)
        return self._plant

    def default_period(self) -> float:
        """The design plant's default control period, s: its physics step times the fewest steps that bring
        the rate to at most 500 Hz (2 ms on mjquad's 1 ms step, 10 ms on a 10 ms step)."""
        plant = self._design_plant()
        return 0.002 if plant is None else default_substeps(plant.timestep) * plant.timestep

    def linearization(self, dt: float):
        """The hover linearisation the design uses, over a hold of dt s, with the body wrench as input."""
        plant = self._design_plant()
        if plant is None:
            plant = analytic_model(self.params, ideal=self.ideal, timestep=dt)
        L = plant.linearize(dt=dt)
        if L.augmented == self.ideal:
            raise InputError(f"{self.name}: the plant to linearise has {'no ' if L.augmented is False else ''}"
                             f"motor lag, the design was asked for {'ideal' if self.ideal else 'lagged'} motors")
        return L.with_input(self._mixer.allocation_inverse, "wrench")

    def weights(self, L) -> tuple[np.ndarray, np.ndarray]:
        """(Q, R) of the design for the linearisation L (module docstring)."""
        q = 1.0 / self.state_scale ** 2
        Q = np.diag(np.concatenate([q, np.zeros(L.n_states - S.SIZE)]))
        Ainv = self._mixer.allocation_inverse
        Rw = np.diag(1.0 / (self.input_fraction * self.params.command_scale) ** 2)
        return Q, Ainv.T @ Rw @ Ainv

    def _design(self, dt: float) -> None:
        if dt not in self._designs:
            L = self.linearization(dt)
            Q, R = self.weights(L)
            K, _ = dlqr(L.Ad, L.Bd, Q, R)
            keep = [i for i, s in enumerate(L.states) if s not in _FREE]
            Ka = np.zeros_like(K)
            Ka[:, keep] = dlqr(L.Ad[np.ix_(keep, keep)], L.Bd[keep], Q[np.ix_(keep, keep)], R)[0]
            decay = float(np.exp(-dt / self.params.motor_tau)) if L.augmented else 0.0
            self._designs[dt] = (L, K, Ka, decay)
        self.design, self.K, self.K_attitude, self._decay = self._designs[dt]
        self._w_act = np.tile(self.params.hover_commands, (self.n_vehicles, 1))

    # --- law -----------------------------------------------------------------------------------------
    def _law(self, X: np.ndarray, ref: np.ndarray) -> Command:
        p, N = self.params, X.shape[0]
        dx, tilt, T_ff, W_ff, att = (np.empty((N, S.SIZE)), np.empty(N), np.empty(N), np.empty((N, 4)),
                                     np.empty((N, 2)))
        psi = X[:, S.PSI]
        _error(X, ref, self.position_loop, np.cos(psi), np.sin(psi), np.cos(X[:, S.PHI]) * np.cos(X[:, S.THETA]),
               p.mass, p.g, self.tilt_max, self.min_cos, dx, tilt, T_ff, W_ff, att)
        full = dx
        if self.design.augmented:
            w_ref = W_ff @ self._mixer.allocation_inverse.T
            full = np.concatenate([dx, self._w_act - w_ref], axis=1)
        K = np.where(self.position_loop[:, None, None], self.K[None], self.K_attitude[None])
        dW = -np.einsum("nij,nj->ni", K, full)
        W = W_ff + dW
        W[:, 0] = (T_ff + dW[:, 0]) / tilt
        return own_command(W, att)

    def observe(self, applied: Applied) -> None:
        """Advance the predicted actuator states with the applied rotor commands (the lag over one period)."""
        if self.design.augmented:
            w = self.params.to_commands(applied.rotor_speeds)
            self._w_act = self._decay * self._w_act + (1.0 - self._decay) * w
