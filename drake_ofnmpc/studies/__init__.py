"""Studies: experiments, sweeps, Monte Carlo, robustness, verdicts, report, metrics and figures."""

from ..exports import lazy_exports

# The names a user imports from this subpackage (docs/api).
__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "run_experiment": "experiments",
        "run_sweep": "sweep",
        "run_roa": "roa",
        "run_montecarlo": "montecarlo",
        "local_cluster": "engine",
        "Engine": "engine",
        "Study": "study",
        "run_study": "study",
        "SweepStudy": "sweep",
        "MonteCarloStudy": "montecarlo",
        "MonteCarloDraws": "montecarlo",
        "RoaStudy": "roa",
        "value_decrease": "verdicts",
        "ball_entry_time": "verdicts",
        "fit_order": "verdicts",
    },
)
