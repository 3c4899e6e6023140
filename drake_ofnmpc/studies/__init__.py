"""Studies: experiments, sweeps, Monte Carlo, robustness, verdicts, report, metrics and figures."""
