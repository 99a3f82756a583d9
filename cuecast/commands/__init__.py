"""Subcommands of `cuecast`, one module each.

A module here defines ``COMMANDS``: a list of :class:`cuecast.cli.Command`.
A command's name may have two words ("mark embed") to sit in a group; the CLI
collects every module of this package, so adding a command is adding a module.
"""
