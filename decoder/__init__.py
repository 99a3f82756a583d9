"""cuecast decoder: marked media in, cuer out (files, and the set-top daemon)."""
