"""One control step of any controller through the public contract (:func:`mjquad.simulate`'s per-step body
for controllers that are not the built-ins' compiled step): compute, the one mixer, the log's row, observe."""
from __future__ import annotations

import numpy as np

from mjquad.controllers import kernel as K
from mjquad.controllers.contract import Applied, Command, as_command, raised
from mjquad.errors import InputError
from mjquad.vehicle.mixer import Mixer


def rotor_speed_refusal(params) -> str:
    """Why a Command(rotor_speeds=...) cannot fly this vehicle (params.actuator is not "speed"), naming its class."""
    if params.wrench:
        return ("a Command(rotor_speeds=...) needs four rotors with ctrl = Omega^2; this vehicle is a body wrench "
                "(one thrust and three moment actuators, no rotors), so command a body wrench "
                "(Command(wrench=...)): it maps to the four actuators directly, each saturated at its ctrlrange")
    return ("a Command(rotor_speeds=...) needs rotor-speed actuators (ctrl = Omega^2); this vehicle's four rotors "
            f"take thrust in N ({params.actuator!r} motors), so command a body wrench instead")


class _ContractStep:
    """One control step of a controller through the public contract, into the log's output row.

    Mixing uses the flight's mixer through the same compiled function as the fast path (so the built-ins
    fly bit-identical flights on both paths), writing straight into the row's columns."""

    def __init__(self, controller, mixer: Mixer, N: int, position_loop: np.ndarray, n_gains: list):
        self.controller, self.mixer, self.N = controller, mixer, N
        self.compute = controller.compute
        self.name = controller.name
        self.observe = getattr(controller, "observe", None)
        if self.observe is not None and not callable(self.observe):
            raise InputError(f"controller {self.name!r}: observe must be a method, got {self.observe!r}")
        self.position_loop = position_loop
        self.all_loop, self.no_loop = bool(position_loop.all()), not position_loop.any()
        self.n_gains = n_gains          # [G] once known (the gains' width is fixed by the first command)
        if mixer.params.actuator != "speed":
            self.lo = self.hi = None    # rotor-speed commands are refused (below)
        else:
            self.lo, self.hi = np.sqrt(mixer.wlim)     # [w_lo, w_hi]: bounds on Omega^2
        self.W = np.empty((N, 4))

    def _actuators(self, w: np.ndarray, out: np.ndarray, bad: np.ndarray) -> None:
        """A Command(actuators=w): w (N, 4) ctrl clipped to each actuator's ctrlrange and applied as given (no
        mixing); the log's per-actuator channel is that of the clipped commands (QuadParams.channel: sqrt for
        rotors, ctrl itself for a body wrench), its wrenches A w of the command and of the clipped command."""
        params, A = self.mixer.params, self.mixer.allocation
        finite = np.asarray(np.isfinite(w).all(axis=1))
        if not finite.all():
            bad |= ~finite
            w = np.where(finite[:, None], w, 0.0)
        clipped = np.clip(w, params.ctrl_low, params.ctrl_high)
        out[:, K.OUT_OMEGA:K.OUT_OMEGA + 4] = params.channel(clipped)
        out[:, K.OUT_SAT] = np.any(clipped != w, axis=1)
        Wc = w @ A.T
        Wc[~finite] = np.nan
        out[:, K.OUT_U:K.OUT_U + 4] = Wc
        out[:, K.OUT_UA:K.OUT_UA + 4] = clipped @ A.T

    def __call__(self, t: float, X: np.ndarray, ref: np.ndarray, out: np.ndarray, gains: np.ndarray,
                 bad: np.ndarray) -> None:
        try:
            cmd = self.compute(t, X, ref)
            if type(cmd) is not Command or cmd.n_vehicles != self.N:
                as_command(cmd, self.N, self.name)          # raises the precise error
        except InputError as exc:      # e.g. a Command of the wrong shape built inside compute
            msg = str(exc)
            raise InputError(msg if msg.startswith(f"controller {self.name!r}") else
                             f"controller {self.name!r}: {msg}") from None
        except Exception as exc:       # a bug in the controller: one line naming it, the cause chained
            raise raised(self.name, "compute", exc) from exc
        mixer, W = self.mixer, self.W
        if cmd.wrench is not None:
            W[:] = cmd.wrench
            if not np.isfinite(W.sum()):
                finite = np.isfinite(W).all(axis=1)
                bad |= ~finite
                out[:, K.OUT_U:K.OUT_U + 4] = W
                W[~finite] = 0.0
            else:
                out[:, K.OUT_U:K.OUT_U + 4] = W
            sat = mixer.mix_into(W, mixer.allocation_inverse, mixer.allocation, out[:, K.OUT_OMEGA:K.OUT_OMEGA + 4],
                                 out[:, K.OUT_UA:K.OUT_UA + 4])
            out[:, K.OUT_SAT] = sat
        elif cmd.actuators is not None:
            self._actuators(cmd.actuators, out, bad)
        else:
            if mixer.params.actuator != "speed":
                raise InputError(f"controller {self.name!r}: {rotor_speed_refusal(mixer.params)}")
            om = cmd.rotor_speeds
            assert om is not None               # a Command holds one of wrench, actuators, rotor_speeds
            finite = np.asarray(np.isfinite(om).all(axis=1))
            if not finite.all():
                bad |= ~finite
                om = np.where(finite[:, None], om, 0.0)
            clipped = np.clip(om, self.lo, self.hi)
            out[:, K.OUT_OMEGA:K.OUT_OMEGA + 4] = clipped
            out[:, K.OUT_SAT] = np.any(clipped != om, axis=1)
            Wc = np.square(np.maximum(om, 0.0)) @ mixer.allocation.T
            Wc[~finite] = np.nan
            out[:, K.OUT_U:K.OUT_U + 4] = Wc
            out[:, K.OUT_UA:K.OUT_UA + 4] = np.square(clipped) @ mixer.allocation.T
        if cmd.lyapunov is not None:
            out[:, K.OUT_V:K.OUT_V + 4] = cmd.lyapunov
        # the attitude reference: the scenario's where it commands phi, theta (position loop off), else the
        # controller's (the row stays NaN when it reports none)
        if self.no_loop:
            out[:, K.OUT_REF:K.OUT_REF + 6] = ref[:, 0:2, :].reshape(-1, 6)
        elif self.all_loop:
            if cmd.attitude_ref is not None:
                out[:, K.OUT_REF:K.OUT_REF + 6] = cmd.attitude_ref.reshape(-1, 6)
        else:
            own = np.nan if cmd.attitude_ref is None else cmd.attitude_ref.reshape(-1, 6)
            out[:, K.OUT_REF:K.OUT_REF + 6] = np.where(self.position_loop[:, None], own,
                                                       ref[:, 0:2, :].reshape(-1, 6))
        if cmd.gains is not None:
            G = cmd.gains.shape[1]
            if not self.n_gains:
                self.n_gains.append(G)
            if G != self.n_gains[0] or G > gains.shape[-1]:
                raise InputError(f"controller {self.name!r}: Command.gains must keep one width (at most "
                                 f"{gains.shape[-1]}) over a flight, got {G} after {self.n_gains[0]}")
            gains[:, :G] = cmd.gains
        if self.observe is not None:
            try:
                self.observe(Applied(t, out[:, K.OUT_OMEGA:K.OUT_OMEGA + 4].copy(),
                                     out[:, K.OUT_UA:K.OUT_UA + 4].copy(), out[:, K.OUT_SAT] > 0.5))
            except InputError:
                raise
            except Exception as exc:
                raise raised(self.name, "observe", exc) from exc
