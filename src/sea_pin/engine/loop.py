r"""The one closed loop: a batch of plants (eq. 13-15) under any :class:`~sea_pin.laws.base.Controller`.

At every controller sample t_k = k dt the law gets the sampled plant state and returns the
torque to hold (plus, optionally, a feed-forward at the RK4 stage times); the plant is then
integrated over the sample period by ``substeps`` fixed RK4 steps
(:class:`~sea_pin.dynamics.plant.PlantRK4`). Work is organised in time chunks: before a
chunk the law prepares it (a generator runs ahead, one batched RNEA call serves the whole
chunk), after it the metrics accumulate (:class:`~sea_pin.engine.metrics.Accumulator`), a
checkpoint may be written and progress is reported. A single run is a batch of one.

Every system's numbers are the same bits whatever its batch, the chunking, or whether the run
was resumed from a checkpoint: batched Pinocchio calls evaluate the same algorithm per
column, the plant's RK4 stages run in compiled loops over the systems (``sea_pin._jit``), and
every sum runs sample after sample.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from functools import partial
from typing import Any

import numpy as np

from .._validation import FloatArray
from ..budget import check_memory, check_work, samples
from ..dynamics.model import SeaRobot
from ..dynamics.oscillator import linear_period
from ..dynamics.plant import WORK, PlantRK4, diverged, divergence_error, spring_torque
from ..dynamics.shaping import motor_loop_margin, two_mass_modes
from ..errors import ConfigurationError, DivergenceError, ParameterError, SeaPinError
from ..laws.base import Command, Controller, PlantState, Systems
from ..laws.pd import motor_torque
from .backend import Backend
from .checkpoint import Checkpoint
from .metrics import INTERVAL_FIELDS, Accumulator, EnergyAccumulator
from .results import RunResult, Trajectory

#: System-samples per time chunk (chunk length = this / batch size, within 8..1000 samples).
CHUNK_SYSTEM_SAMPLES = 32768

#: Largest h * omega of the free-motor (passive) modes; keeps the energy drift of a 10 s
#: passive run below 1e-6 relative (RK4's error grows like (h omega)^5.6 here).
PASSIVE_H_OMEGA = 0.05
#: Largest h * omega of the PD-held modes (the motor loop is sampled at the rate anyway).
HELD_H_OMEGA = 0.1

#: Bytes kept per system, sample and joint by a run that keeps its time series (about 30
#: arrays of plant, desired and law signals).
KEPT_BYTES = 30 * 8

#: Bytes per system and joint of the plant's work row (the step in progress:
#: :data:`~sea_pin.dynamics.plant.WORK` numbers per joint).
WORK_BYTES = WORK * 8
#: Bytes per system, plant RK4 substep and joint that a chunk holds for every sample: the
#: feed-forward at the stage times (2 per substep).
STAGE_BYTES = 2 * 8
#: Largest memory of one chunk's stage arrays [bytes]: the default chunk is shortened to fit.
CHUNK_BYTES = 128 * 1024**2

#: Callbacks that every run of this process reports its progress to (:func:`observe_progress`).
_OBSERVERS: list[Callable[[float], None]] = []


@contextlib.contextmanager
def observe_progress(callback: Callable[[float], None]) -> Iterator[None]:
    """Within the block, every run of this process also reports its progress to ``callback``.

    ``callback`` gets the simulated system-seconds of every chunk (as :func:`simulate`'s
    ``progress``), whoever started the run: e.g. a progress bar over all the runs of a study.
    """
    _OBSERVERS.append(callback)
    try:
        yield
    finally:
        _OBSERVERS.remove(callback)


def fastest_modes(robot: SeaRobot) -> tuple[float, float]:
    """Largest natural frequencies [rad/s] of the linearised link+motor system at q*.

    With free motors and with motors held by the PD loop (:func:`two_mass_modes`).
    """
    p = robot.params
    M, K_eff = robot.mass_matrix(robot.q_star), robot.effective_stiffness()
    free, _ = two_mass_modes(M, p.motor_inertia, p.stiffness, K_eff)
    held, _ = two_mass_modes(M, p.motor_inertia, p.stiffness, K_eff, p.kp)
    return math.sqrt(max(float(free.max()), 0.0)), math.sqrt(max(float(held.max()), 0.0))


def auto_substeps(robot: SeaRobot) -> float:
    """Default RK4 substeps per controller sample from the fastest linearised modes at q*.

    ``max(ceil(dt w_free / 0.05), ceil(dt w_held / 0.1))`` with w_free, w_held from
    :func:`fastest_modes`. paper-sim: 4, paper-hw: 5. Returned as a float so that absurd
    values (a stiffness of 1e30, a controller rate of 1e-300 Hz: inf) can be reported rather
    than overflow.
    """
    w_free, w_held = fastest_modes(robot)
    dt = robot.params.dt
    ratios = (dt * w_free / PASSIVE_H_OMEGA, dt * w_held / HELD_H_OMEGA)
    return float(max(1, *(math.ceil(r) if math.isfinite(r) else math.inf for r in ratios)))


def _robots(robots: SeaRobot | Sequence[SeaRobot], name: str) -> tuple[SeaRobot, ...]:
    out = (robots,) if isinstance(robots, SeaRobot) else tuple(robots)
    if not out or not all(isinstance(r, SeaRobot) for r in out):
        raise ParameterError(f"{name} must be a SeaRobot or a non-empty sequence of them")
    return out


def make_systems(
    robots: SeaRobot | Sequence[SeaRobot],
    duration: float,
    *,
    models: SeaRobot | Sequence[SeaRobot] | None = None,
    substeps: int | None = None,
    mode: int = 0,
    lambda0: float | None = None,
    keep: bool = False,
    threads: int | None = None,
) -> Systems:
    """The batch a law controls, after checking that the run is sane and affordable.

    See :func:`simulate` for the arguments.

    Raises:
        ConfigurationError: Robots that cannot run together, or a run beyond the work or
            memory limits (:mod:`sea_pin.budget`).
    """
    plant = _robots(robots, "robots")
    nominal = plant if models is None else _robots(models, "models")
    if len(nominal) != len(plant):
        raise ConfigurationError(
            f"{len(plant)} plant robots but {len(nominal)} models; give one model per robot"
        )
    n = plant[0].n
    dts = {r.params.dt for r in plant + nominal}
    if any(r.n != n for r in plant + nominal) or len(dts) > 1:
        raise ConfigurationError(
            "the systems of a batch need the same joints and controller rate; got "
            f"{sorted({r.n for r in plant + nominal})} joints and rates {sorted(1 / d for d in dts)} Hz"
        )
    dt = dts.pop()
    steps = samples(duration, dt)
    nb = len(plant)
    if substeps is None:
        needed = max(auto_substeps(r) for r in plant)
        if not needed <= 1e9:
            w = max(fastest_modes(r)[0] for r in plant)
            raise ConfigurationError(
                f"the plant's fastest linearised mode is {w:.3g} rad/s: at {1 / dt:g} Hz that needs "
                f"{needed:.3g} RK4 substeps per sample; check the stiffness "
                f"{plant[0].params.stiffness.tolist()} Nm/rad and motor inertia, or give substeps explicitly"
            )
        substeps = int(needed)
    elif int(substeps) != substeps or substeps < 1:
        raise ConfigurationError(f"substeps={substeps!r} must be a positive integer")
    substeps = int(substeps)
    check_work(
        f"the plant of {nb} run(s) x {steps + 1} samples x {substeps} RK4 substeps",
        float(nb) * steps * substeps,
        "shorten the run, coarsen the grid, or lower the stiffness / give fewer --substeps",
    )
    check_memory(
        f"one sample of {nb} run(s) at {substeps} RK4 substeps (the motor torques at its stage times)",
        2.0 * substeps * nb * n * STAGE_BYTES + nb * n * WORK_BYTES,
        "lower the stiffness or give fewer --substeps",
    )
    if keep:
        check_memory(
            f"{nb} run(s) of {steps + 1} samples x {n} joints",
            float(nb) * (steps + 1) * n * KEPT_BYTES,
            "shorten the run or keep no time series",
        )
    shapings, errors = Systems.shape(nominal, mode=mode, lambda0=lambda0)
    backend = Backend([r.model for r in nominal], threads)
    return Systems(
        robots=plant,
        models=nominal,
        shapings=shapings,
        dt=dt,
        substeps=substeps,
        steps=steps,
        backend=backend,
        setup_errors=errors,
        keep=keep,
    )


def simulate(
    robots: SeaRobot | Sequence[SeaRobot],
    law: Controller,
    duration: float,
    *,
    models: SeaRobot | Sequence[SeaRobot] | None = None,
    substeps: int | None = None,
    mode: int = 0,
    lambda0: float | None = None,
    keep: bool | None = None,
    chunk: int | None = None,
    threads: int | None = None,
    checkpoint: Checkpoint | None = None,
    progress: Callable[[float], None] | None = None,
    energy: bool = True,
) -> Any:
    """Run a law on one robot or on a batch of robots (same model, any SEA parameters).

    Args:
        robots: The plant: one robot, or one per system.
        law: The closed-loop law (it is bound to this batch; reuse it for another run).
        duration: Run length [s].
        models: What the law believes the robots are (nominal models, e.g. for model-error
            studies); default the plant itself.
        substeps: Plant RK4 steps per sample; default :func:`auto_substeps` (the finest over
            the batch: give it explicitly when a system's numbers must not depend on its batch).
        mode: Which intrinsic mode sets lambda0 (0 = the first, eq. 22).
        lambda0: Explicit lambda0 [1/s^2] overriding ``mode``.
        keep: Keep the time series (default: for a single robot, not for a batch).
        chunk: Samples per time chunk (default from :data:`CHUNK_SYSTEM_SAMPLES`).
        threads: Pinocchio threads (default one).
        checkpoint: Save the state at chunk boundaries and resume from it.
        progress: Called after every chunk with the simulated system-seconds it added.
        energy: Account the motor energy (elastic and rigid, SPEC §10) in the results.

    Returns:
        A :class:`~sea_pin.engine.results.RunResult` for a single robot, else a list of them.
    """
    single = isinstance(robots, SeaRobot)
    keep = single if keep is None else bool(keep)
    systems = make_systems(
        robots,
        duration,
        models=models,
        substeps=substeps,
        mode=mode,
        lambda0=lambda0,
        keep=keep,
        threads=threads,
    )
    engine = Engine(systems, law, chunk=chunk, threads=threads, energy=energy)
    results = engine.run(checkpoint=checkpoint, progress=progress)
    return results[0] if single else results


class Engine:
    """The closed loop of one batch (see the module docstring).

    Args:
        systems: The batch (:func:`make_systems`).
        law: The law.
        chunk: Samples per time chunk (default from :data:`CHUNK_SYSTEM_SAMPLES`).
        threads: Pinocchio threads of the plant's backend.
        energy: Account the motor energy (:class:`~sea_pin.engine.metrics.EnergyAccumulator`).
    """

    def __init__(
        self,
        systems: Systems,
        law: Controller,
        *,
        chunk: int | None = None,
        threads: int | None = None,
        energy: bool = True,
    ) -> None:
        self.systems, self.law, self.account_energy = systems, law, energy
        nb, n = systems.nb, systems.n
        self.n, self.nb = n, nb
        if chunk is None:
            chunk = int(np.clip(CHUNK_SYSTEM_SAMPLES // nb, 8, 1000))
            chunk = max(1, min(chunk, CHUNK_BYTES // (nb * systems.substeps * n * STAGE_BYTES)))
        if int(chunk) != chunk or chunk < 1:
            raise ParameterError(f"chunk={chunk!r} must be a positive integer")
        self.chunk = int(chunk)
        self._intervals = np.zeros((0, nb, len(INTERVAL_FIELDS) + n))
        models = [r.model for r in systems.robots]
        # the plant's backend: the law's own when the law's models are the plant's
        same = tuple(r.model for r in systems.models) == tuple(models)
        self.backend = (
            systems.backend if same and isinstance(systems.backend, Backend) else Backend(models, threads)
        )
        plant = systems.robots

        def stack(name: str) -> FloatArray:
            return np.stack([np.asarray(getattr(r.params, name), float) for r in plant])

        self.step = PlantRK4(
            stack("stiffness"),
            stack("damping"),
            stack("motor_inertia"),
            systems.dt / systems.substeps,
            self.backend.plant_aba(),
        )
        K_eff = np.stack([s.K_eff if s is not None else np.eye(n) for s in systems.shapings])
        lam = np.where(np.isfinite(systems.lambda0), systems.lambda0, 1.0)
        self.acc = Accumulator(
            n,
            stack("stiffness"),
            K_eff,
            lam,
            stack("deflection_limit"),
            stack("torque_limit"),
            plant[0].joint_range,
            systems.backend.mass,
            systems.keep,
        )
        self.K, self.D = stack("stiffness"), stack("damping")
        self.energy = EnergyAccumulator(
            {
                k: stack(k)
                for k in (
                    "gear_ratio",
                    "torque_constant",
                    "gearbox_efficiency",
                    "winding_resistance",
                    "damping",
                    "motor_inertia",
                )
            },
            linear_period(lam),
            self.backend.rnea,
            systems.dt / systems.substeps,
        )

    def run(
        self, *, checkpoint: Checkpoint | None = None, progress: Callable[[float], None] | None = None
    ) -> list[RunResult]:
        """Integrate the whole run and return one record per system."""
        s, law, n, nb = self.systems, self.law, self.n, self.nb
        samples, dt = s.steps + 1, s.dt
        x = np.array(law.start(s), dtype=float)
        if x.shape != (nb, 4 * n):
            raise ConfigurationError(
                f"{type(law).__name__}.start returned states of shape {x.shape}, "
                f"expected ({nb}, {4 * n}) (q, dq, theta, dtheta per system)"
            )
        self.x0 = x.copy()
        self.rest = np.array(self.x0)
        alive = np.ones(nb, dtype=bool)
        plant_errors: dict[int, SeaPinError] = {}
        kept: list[tuple[FloatArray, FloatArray]] = []
        k_start = 0
        observers = [*_OBSERVERS, *([] if progress is None else [progress])]

        def report(system_seconds: float) -> None:
            for callback in observers:
                callback(system_seconds)

        saved = checkpoint.load() if checkpoint is not None else None
        if saved is not None:
            k_start, x, alive = saved["k"], saved["x"], saved["alive"]
            plant_errors, kept = saved["plant_errors"], saved["kept"]
            law.load_state_dict(saved["law"])
            self.acc.load_state_dict(saved["acc"])
            self.energy.load_state_dict(saved["energy"])
            self.x0 = saved["x0"]
            report(min(k_start, samples - 1) * dt * nb)
        last_save = time.monotonic()
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for k0 in range(k_start, samples, self.chunk):
                k1 = min(k0 + self.chunk, samples)
                x = self._chunk(k0, k1, x, alive, plant_errors, kept)
                report((min(k1, samples - 1) - k0) * dt * nb)
                if (checkpoint is not None and k1 < samples
                        and time.monotonic() - last_save >= checkpoint.every):
                    checkpoint.save(
                        {
                            "k": k1,
                            "x": x,
                            "alive": alive,
                            "plant_errors": plant_errors,
                            "kept": kept,
                            "law": law.state_dict(),
                            "acc": self.acc.state_dict(),
                            "energy": self.energy.state_dict(),
                            "x0": self.x0,
                        }
                    )
                    last_save = time.monotonic()
        windows, failed = law.evaluation_windows(), law.failed()
        return [self._result(b, x, plant_errors, kept, windows, failed) for b in range(nb)]

    def _chunk(
        self,
        k0: int,
        k1: int,
        x: FloatArray,
        alive: np.ndarray,
        plant_errors: dict[int, SeaPinError],
        kept: list[tuple[FloatArray, FloatArray]],
    ) -> FloatArray:
        s, law, n = self.systems, self.law, self.n
        samples, dt, substeps = s.steps + 1, s.dt, s.substeps
        law.prepare(k0, k1)
        length = k1 - k0
        states = np.empty((length, self.nb, 4 * n))  # the sampled plant states of the chunk
        tau_m = np.empty((length, self.nb, n))  # the motor torque at each sample
        if len(self._intervals) < length:  # kept from chunk to chunk
            self._intervals = np.zeros((length, self.nb, len(INTERVAL_FIELDS) + n))
        intervals = self._intervals[:length]
        step = self.step
        x = np.array(x)
        state = PlantState(x[:, :n], x[:, n : 2 * n], x[:, 2 * n : 3 * n], x[:, 3 * n :])  # views of x
        for c in range(length):
            k = k0 + c
            states[c] = x
            out = law.control(k, k * dt, state)
            if isinstance(out, Command):
                held, stages = out
            else:
                held, stages = out, None
            if stages is None:  # the torque at the RK4 stage times, (nb, 2 substeps + 1, n)
                tau_m[c] = held
                torques = np.broadcast_to(held[:, None], (self.nb, 2 * substeps + 1, n))
            else:
                torques = motor_torque(held[:, None], stages)
                tau_m[c] = torques[:, 0]
            if k + 1 >= samples or not alive.any():
                intervals[c] = 0.0
                continue
            each = partial(self.energy.interval, out=intervals[c]) if self.account_energy else None
            x[:] = step.advance(x, torques, substeps, each)
            bad = diverged(x) & alive
            if bad.any():
                for b in np.flatnonzero(bad).tolist():
                    plant_errors[b] = divergence_error(x[b], (k + 1) * dt, n)
                alive &= ~bad
                x[:] = np.where(alive[:, None], x, self.rest)
        if self.systems.keep:
            kept.append((states, tau_m))
        q, dq, th, dth = (states[..., j * n : (j + 1) * n] for j in range(4))
        t = (k0 + np.arange(length)) * dt
        windows = law.evaluation_windows()
        self.acc.update(t, dt, q, dq, th, dth, tau_m, windows, law.reference(k0, k1))
        if not self.account_energy:
            return x
        last = None
        if k1 >= samples:  # the run's last sample is not stepped over: its link acceleration directly
            tau = spring_torque(q[-1], dq[-1], th[-1], dth[-1], self.K, self.D)
            last = self.backend.aba(np.ascontiguousarray(q[-1]), np.ascontiguousarray(dq[-1]), tau)
        self.energy.update(t, dt, q, dq, intervals, min(k1, samples - 1) - k0, windows, last)
        return x

    def _result(
        self,
        b: int,
        x: FloatArray,
        plant_errors: dict[int, SeaPinError],
        kept: list[tuple[FloatArray, FloatArray]],
        windows: FloatArray,
        failed: dict[int, SeaPinError],
    ) -> RunResult:
        s, law, n = self.systems, self.law, self.n
        robot, model, shaping = s.robots[b], s.models[b], s.shapings[b]
        lam = shaping.lambda0 if shaping is not None else float("nan")
        margin = (
            motor_loop_margin(model.params.kp, model.params.motor_inertia, float(shaping.eigenvalues[-1]))
            if shaping is not None
            else np.array([])
        )
        common: dict[str, Any] = {
            "robot": robot.name,
            "law": law.name,
            "stiffness": robot.params.stiffness,
            "lambda0": lam,
            "motor_loop_margin": margin,
        }
        err = failed.get(b) or plant_errors.get(b)
        if err is not None:
            status = "diverged" if isinstance(err, DivergenceError) else "failed"
            return RunResult.of_error(status, err, **common)
        window = windows[b]
        metrics = (
            self.acc.metrics(b, (float(window[0]), float(window[1]))) if np.all(np.isfinite(window)) else None
        )
        limits = self.acc.limit_checks(b)
        if metrics is None:
            status = "incomplete"
            if not np.all(np.isfinite(window)):
                reason = law.unfinished(b)
            else:
                reason = (
                    f"evaluation window ({window[0]:.4g}, {window[1]:.4g}) s holds fewer than two "
                    "samples; lengthen the sustain phase or the run"
                )
        else:
            exceeded = [c.name for c in limits if c.exceeded]
            status = "limit" if exceeded else "ok"
            reason = "" if not exceeded else "limits exceeded: " + ", ".join(exceeded)
        max_amp, sustain_amp = self.acc.amplitudes(b)
        energy = (None if metrics is None or not self.account_energy
                  else self.energy.report(b, metrics.window, law.cycle_period(b)))
        trajectory = None
        if s.keep:
            states = np.concatenate([a for a, _ in kept])[:, b]
            tau_m = np.concatenate([t for _, t in kept])[:, b]
            series = self.acc.series()
            desired = law.desired_trajectory(b)
            trajectory = Trajectory(
                t=np.arange(len(states)) * s.dt,
                q=states[:, :n],
                dq=states[:, n : 2 * n],
                theta=states[:, 2 * n : 3 * n],
                dtheta=states[:, 3 * n :],
                tau_m=tau_m,
                lambda1=series[:, b] if series is not None else np.array([]),
                desired=desired,
            )
        return RunResult(
            status=status,
            reason=reason,
            metrics=metrics,
            limits=limits,
            phases=tuple(law.phases(b)),
            max_amplitude=max_amp,
            sustain_amplitude=sustain_amp,
            final_state=np.array(x[b]),
            energy_initial=robot.total_energy(*_split(self.x0[b], n)),
            energy_final=robot.total_energy(*_split(x[b], n)),
            info=law.info(b),
            energy=energy,
            trajectory=trajectory,
            **common,
        )


def _split(x: FloatArray, n: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    return x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]
