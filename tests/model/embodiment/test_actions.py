import numpy as np
import pytest
from support.robots import coupled_tendon_robot

from metacontroller.model.embodiment import ActionCodec, EmbodimentSpec
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.suite import EMBODIMENTS, embodiment_spec


@pytest.mark.parametrize("name", sorted(EMBODIMENTS))
def test_round_trip_and_range(name):
    spec = embodiment_spec(name)
    codec = ActionCodec(spec)
    low, high = spec.ctrlrange.T
    ctrl = np.random.default_rng(0).uniform(low, high, size=(64, spec.nu))
    tokens = codec.encode(ctrl)
    assert tokens.shape == (64, spec.num_tokens)
    assert np.all(np.abs(tokens) <= 1.0)
    assert np.all(tokens[:, ~spec.actuated_mask] == 0.0)
    np.testing.assert_allclose(codec.decode(tokens), ctrl, atol=1e-12)


def test_gear_and_axis_sign_are_respected():
    # walker's hinges turn about (0, -1, 0): a positive control is a negative torque about the canonical +y.
    spec = embodiment_spec("walker")
    tokens = ActionCodec(spec).encode(np.ones(spec.nu))
    assert np.all(tokens[spec.actuated_mask] == -1.0)


def test_coupled_fixed_tendons_decode_by_least_squares():
    spec = EmbodimentSpec.from_mjcf(coupled_tendon_robot())
    codec = ActionCodec(spec)
    ctrl = np.array([[0.3, -0.2], [-1.0, 0.5]])
    np.testing.assert_allclose(codec.decode(codec.encode(ctrl)), ctrl, atol=1e-12)
    # Out-of-range requests are clipped to each actuator's own ctrlrange.
    assert np.all(np.abs(codec.decode(np.array([1.0, 1.0]))) <= [1.0, 0.5])


def test_wrong_sizes_are_refused():
    codec = ActionCodec(embodiment_spec("cheetah"))
    with pytest.raises(InvalidInputError, match="6 entries"):
        codec.encode(np.zeros(5))
    with pytest.raises(InvalidInputError, match="9 entries"):
        codec.decode(np.zeros(3))
