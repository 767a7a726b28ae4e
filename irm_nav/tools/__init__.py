"""The command lines of the tools (`python -m experiments.<tool>` runs `main` of the module
of that name here): evaluate, sweep, render, bench, show_scene, time_to_result, tune_dwa.
Each is a `irm_nav.cli.Command` and a `main(argv)`; the work is done by the library."""
