"""Progress bars for the long commands: a tqdm bar with counts and ETA on
a terminal, nothing when stderr is not one (logs, CI, pipes)."""

import sys
import time


class CaseProgress:
    """A `progress(done, total, case)` callback for `sweep.run_cases`."""

    def __init__(self, label: str, stream=None):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar = None
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int, case=None) -> None:
        if not self.enabled:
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
        return time.perf_counter() - self.t0
