"""The visualiser's Dynamic mode: the paper's §3.3 run played step by step in a background thread.

Play runs :class:`fds_core.dynamics.Simulator` (or, with the ORCA controller,
:class:`fds_core.crowds.OrcaSimulator`) at a chosen number of steps per second;
Step runs one; Reset starts over from the session's scenario, with the options
chosen (:meth:`DynamicPlayer.configure`: the controller, and whether the plan
predicts the obstacles or takes them where they are now).
Every step goes to ``publish`` (the session draws it); nothing here knows
viser.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable
from typing import Literal

from fds_core.crowds import OrcaSimulator
from fds_core.dynamics import Simulator, StepRecord
from fds_core.scenario import Scenario

Runner = Simulator | OrcaSimulator


class DynamicPlayer:
    def __init__(
        self,
        publish: Callable[[Runner, StepRecord], None],
        on_error: Callable[[str], None],
        name: str = "dynamic",
    ) -> None:
        self._publish = publish
        self._on_error = on_error
        self._cond = threading.Condition()
        self._sim: Runner | None = None
        self.controller = "fds"  # or "orca"
        self.predict: Literal["time", "nearest"] | bool | None = None  # None: the scenario's simulation.predict
        self._playing = False
        self._steps = 0
        self._rate = 2.0  # steps per second
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def configure(self, controller: str, predict: Literal["time", "nearest"] | bool | None) -> None:
        """The options the next :meth:`reset` runs with."""
        if controller not in ("fds", "orca"):
            raise ValueError(f"controller: 'fds' or 'orca', got {controller!r}")
        with self._cond:
            self.controller, self.predict = controller, predict

    def _runner(self, scenario: Scenario) -> Runner:
        if self.predict is not None and self.predict != scenario.simulation.predict:
            sim = scenario.simulation.model_copy(update={"predict": "time" if self.predict is True else self.predict})
            scenario = scenario.model_copy(update={"simulation": sim})
        return OrcaSimulator(scenario) if self.controller == "orca" else Simulator(scenario)

    def reset(self, scenario: Scenario) -> None:
        runner = self._runner(scenario)  # ORCA missing raises here, before the run changes
        with self._cond:
            self._sim = runner
            self._playing = False
            self._steps = 0
            self._cond.notify_all()

    @property
    def simulator(self) -> Runner | None:
        return self._sim

    @property
    def playing(self) -> bool:
        return self._playing

    def play(self) -> None:
        with self._cond:
            self._playing = True
            self._cond.notify_all()

    def pause(self) -> None:
        with self._cond:
            self._playing = False

    def step(self) -> None:
        with self._cond:
            self._steps += 1
            self._cond.notify_all()

    def set_rate(self, steps_per_second: float) -> None:
        with self._cond:
            self._rate = max(0.1, float(steps_per_second))

    def close(self, timeout: float = 2.0) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (self._sim is None or self._sim.done or not (self._playing or self._steps)):
                    self._cond.wait()
                if self._closed:
                    return
                sim = self._sim
                if self._steps:
                    self._steps -= 1
                delay = 1.0 / self._rate
            assert sim is not None
            try:
                record = sim.step()
            except Exception as e:  # shown in the session; the player goes on
                self._on_error("dynamic step failed: " + traceback.format_exception_only(type(e), e)[-1].strip())
                with self._cond:
                    self._playing = False
                continue
            if record is not None and sim is self._sim:
                self._publish(sim, record)
            with self._cond:  # pace the playback; a pause, reset or close cuts the wait short
                if self._playing and not self._closed:
                    self._cond.wait(delay)
