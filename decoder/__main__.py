import sys

from cuecast.cli import main

sys.exit(main(prog="python -m decoder", side="decoder"))
