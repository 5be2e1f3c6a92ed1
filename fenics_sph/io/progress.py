"""A progress display for long runs, on rank 0: time, step, dt, steps per second and the
estimated time left; a line rewritten in place on a terminal, plain log lines otherwise."""

from __future__ import annotations

import logging
import sys
import time

__all__ = ["Progress"]

log = logging.getLogger("fenics_sph.progress")


def _hms(s: float) -> str:
    if s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    h, r = divmod(s, 3600)
    m, sec = divmod(r, 60)
    return f"{h:d}:{m:02d}:{sec:02d}" if h else f"{m:d}:{sec:02d}"


class Progress:
    """Shows the progress of a run on rank 0 (attach with ``sim.output(fs.io.Progress())``).

    On a terminal the line is rewritten in place every ``every`` seconds of wall time; when
    the stream is not a terminal (a log file, a batch job) a plain line is written instead
    (to ``stream``, or with ``use_logging=True`` through the ``fenics_sph.progress``
    logger at INFO).

    Args:
        every: wall-clock interval between updates, s (default 2).
        stream: where to write (default ``sys.stdout``).
        use_logging: write through :mod:`logging` instead of the stream when the stream is
            not a terminal.

    The estimated time left is ``(t_end - t) / (simulated time per wall second)`` over the
    run so far (``t_end`` of the :meth:`Simulation.run` in progress).
    """

    def __init__(self, every: float = 2.0, *, stream=None, use_logging: bool = False):
        if not float(every) >= 0.0:
            raise ValueError(f"every={every!r}: must be >= 0 s")
        self.every = float(every)
        self.stream = stream
        self.use_logging = bool(use_logging)
        self.lines: list[str] = []    # every line shown (for tests and logs)
        self._rank0 = True

    def open(self, sim) -> None:
        self._rank0 = sim.comm.rank == 0
        self._wall0 = self._last = time.perf_counter()
        self._step0, self._t0 = sim.step_count, sim.t
        self._tty = False
        stream = self.stream if self.stream is not None else sys.stdout
        try:
            self._tty = bool(stream.isatty())
        except (AttributeError, ValueError):
            self._tty = False
        self._open_line = False

    def line(self, sim, now: float | None = None) -> str:
        """The progress text of the current state."""
        now = time.perf_counter() if now is None else now
        wall = max(now - self._wall0, 1e-12)
        rate = (sim.step_count - self._step0) / wall
        t_end = getattr(sim, "t_end", None)
        eta = float("nan")
        if t_end is not None and sim.t > self._t0:
            eta = (t_end - sim.t) * wall / (sim.t - self._t0)
        txt = (f"t = {sim.t:.4e} s, step {sim.step_count}, dt = {sim.dt:.3e} s, "
               f"{rate:.1f} steps/s")
        if t_end is not None:
            txt += f", {100.0 * sim.t / t_end:5.1f}%, {_hms(eta)} left"
        return txt

    def _show(self, txt: str, final: bool = False) -> None:
        self.lines.append(txt)
        stream = self.stream if self.stream is not None else sys.stdout
        if self._tty:
            stream.write("\r" + txt.ljust(100) + ("\n" if final else ""))
            stream.flush()
            self._open_line = not final
        elif self.use_logging:
            log.info("%s", txt)
        else:
            stream.write(txt + "\n")
            stream.flush()

    def maybe_write(self, sim) -> None:
        if not self._rank0 or sim.step_count == self._step0:
            return
        now = time.perf_counter()
        t_end = getattr(sim, "t_end", None)
        at_end = t_end is not None and sim.t >= t_end * (1.0 - 1e-14)
        if now - self._last >= self.every or at_end:
            self._show(self.line(sim, now), final=at_end)
            self._last = now

    def write_final(self, sim) -> None:
        if self._rank0 and self._open_line:
            stream = self.stream if self.stream is not None else sys.stdout
            stream.write("\n")
            self._open_line = False

    def close(self) -> None:
        self.write_final(None)
