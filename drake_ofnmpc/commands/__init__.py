"""The `ofnmpc` commands, one module each (`run`, `reproduce`, `sweep`, `roa`,
`montecarlo`): each has ``add_parser(sub, names)`` and ``main(args)``.
What they share is in `common` (output folders, scenario loading, shared
options), `base` (usage errors, exit codes, option types) and `scheduler`
(a Dask scheduler checked before anything is written). `drake_ofnmpc.cli`
gathers them into one parser."""
