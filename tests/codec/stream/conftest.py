import pytest

from lab.stream import corpus


@pytest.fixture(scope="session")
def french_score():
    """About a minute of generated French subtitles (test split), Table II phasing."""
    return corpus.french_score(60, seed=11, split="test")


@pytest.fixture(scope="session")
def french_score_attina():
    return corpus.french_score(40, seed=12, split="test", timing="attina", syl_rate=(5.5, 7.0))
