"""cuecast encoder: subtitles and programme in, marked programme out."""
