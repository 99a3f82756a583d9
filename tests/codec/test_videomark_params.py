"""The video carrier's constants: the format apart from the settings."""

from codec.videomark import params


def test_every_constant_is_format_derived_or_tuning_and_only_one():
    groups = (params.FORMAT, params.DERIVED, params.TUNING)
    names = [n for g in groups for n in g]
    assert len(names) == len(set(names))
    constants = {n for n, v in vars(params).items() if n.isupper() and isinstance(v, (int, float, str))}
    assert constants == set(names)
    assert all(hasattr(params, n) for n in names)
