"""The cuecast command line: one `cuecast` command, a subcommand per job.

The library lives in `codec`, `encoder` and `decoder`; this package only
parses arguments, shows progress and prints results (human or `--json`).
"""
