"""Progress of the long commands: a tqdm bar with counts and ETA on a
terminal; off a terminal (logs, CI, pipes) a plain line with the counts and
the ETA at most every `CaseProgress.INTERVAL` seconds."""

import sys
import time


class CaseProgress:
    """A `progress(done, total, case)` callback for `sweep.run_cases`."""

    INTERVAL = 30.0
    """Seconds between two plain lines off a terminal."""

    def __init__(self, label: str, stream=None, clock=time.perf_counter):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar = None
        self.clock = clock
        self.t0 = clock()
        self._last = self.t0
        self._first = None  # (time, done) of the first call: resumed cases

    def _line(self, done: int, total: int) -> None:
        """Off a terminal: '<label>: d/t cases, s elapsed, ETA e s', at most
        every INTERVAL seconds, none at the end (the command's own line)."""
        now = self.clock()
        if self._first is None:
            self._first = (now, done)
        if done >= total or now - self._last < self.INTERVAL:
            return
        self._last = now
        t_first, d_first = self._first
        rate = (done - d_first) / max(now - t_first, 1e-9)
        eta = f", ETA {(total - done) / rate:.0f} s" if rate > 0 else ""
        print(
            f"{self.label}: {done}/{total} cases, {now - self.t0:.0f} s{eta}",
            file=self.stream,
            flush=True,
        )

    def __call__(self, done: int, total: int, case=None) -> None:
        if not self.enabled:
            self._line(done, total)
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total,
                initial=done,
                desc=self.label,
                unit="case",
                file=self.stream,
            )
        self.bar.update(done - self.bar.n)
        if done >= total:
            self.bar.close()

    def elapsed(self) -> float:
        return self.clock() - self.t0
