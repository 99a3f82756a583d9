"""Generated test material (no recorded audio is available): music, beds, speech mixes, noise."""
