"""Test material: generated music, beds, speech mixes and noise; recorded speech and music from Debian (recorded.py)."""
