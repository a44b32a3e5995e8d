import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support.robots import reacher

from metacontroller.model.embodiment import EmbodimentSpec, Normalizer, StateTokenizer
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.suite import EMBODIMENTS, embodiment_spec

angles = st.floats(-3.0, 3.0)


def _random_state(spec, rng, steps=7):
    return (
        rng.normal(size=(steps, spec.nq)) * 0.5,
        rng.normal(size=(steps, spec.nv)),
        rng.normal(size=(steps, spec.extras_dim)),
    )


@pytest.mark.parametrize("name", sorted(EMBODIMENTS))
def test_shapes_and_unit_circle(name):
    spec = embodiment_spec(name)
    qpos, qvel, extras = _random_state(spec, np.random.default_rng(0))
    features = StateTokenizer(spec)(qpos, qvel, extras if spec.extras_dim else None)
    assert features.shape == (7, spec.num_tokens, 3)
    assert np.all(np.isfinite(features))
    hinge = spec.kind_ids == 1
    np.testing.assert_allclose(features[:, hinge, 0] ** 2 + features[:, hinge, 1] ** 2, 1.0)


@settings(max_examples=25, deadline=None)
@given(shoulder=angles, elbow=angles)
def test_hinge_angle_is_the_child_links_world_angle(shoulder, elbow):
    spec = EmbodimentSpec.from_mjcf(reacher(2))
    features = StateTokenizer(spec)(np.array([shoulder, elbow]), np.array([0.5, -0.25]))[0]
    world = shoulder + elbow
    np.testing.assert_allclose(features[1, :2], [np.sin(world), np.cos(world)], atol=1e-9)
    np.testing.assert_allclose(features[:, 2], [0.5, 0.25], atol=1e-9)  # world angular velocities


@settings(max_examples=25, deadline=None)
@given(shift=st.floats(-100.0, 100.0), turns=st.integers(-3, 3))
def test_root_translation_and_two_pi_wraps_do_not_change_tokens(shift, turns):
    spec = embodiment_spec("walker")
    tokenizer = StateTokenizer(spec)
    qpos, qvel, _ = _random_state(spec, np.random.default_rng(1), steps=1)
    moved = qpos.copy()
    names = [t.name for t in spec.tokens]
    moved[:, spec.tokens[names.index("rootx")].qpos_adr] += shift
    moved[:, spec.tokens[names.index("rooty")].qpos_adr] += 2 * np.pi * turns
    np.testing.assert_allclose(tokenizer(moved, qvel), tokenizer(qpos, qvel), atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(angle=angles, velocity=st.floats(-5.0, 5.0))
def test_mirrored_axes_give_identical_tokens(angle, velocity):
    plus = EmbodimentSpec.from_mjcf(reacher(1).replace('axis="0 0 1"', 'axis="0 0 1"'))
    minus = EmbodimentSpec.from_mjcf(reacher(1).replace('axis="0 0 1"', 'axis="0 0 -1"'))
    a = StateTokenizer(plus)(np.array([angle]), np.array([velocity]))
    b = StateTokenizer(minus)(np.array([-angle]), np.array([-velocity]))
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_extras_fill_the_global_token():
    spec = embodiment_spec("reacher")
    features = StateTokenizer(spec)(np.zeros(2), np.zeros(2), np.array([0.1, -0.2]))
    np.testing.assert_allclose(features[0, -1], [0.1, -0.2, 0.0])


@pytest.mark.parametrize(
    ("qpos", "qvel", "extras", "message"),
    [
        (np.zeros(3), np.zeros(2), np.zeros(2), r"qpos must have shape \[T, 2\]"),
        (np.zeros(2), np.array([0.0, np.nan]), np.zeros(2), "qvel has a non-finite value at step 0"),
        (np.zeros(2), np.zeros(2), None, "extras of size 2 are required"),
        (np.zeros((2, 2)), np.zeros((3, 2)), np.zeros((2, 2)), "qpos has 2 steps but qvel has 3"),
    ],
)
def test_bad_state_is_refused(qpos, qvel, extras, message):
    with pytest.raises(InvalidInputError, match=message):
        StateTokenizer(embodiment_spec("reacher"))(qpos, qvel, extras)


def test_normalizer_scales_velocities_and_keeps_sin_cos():
    spec = embodiment_spec("cartpole")
    qpos, qvel, _ = _random_state(spec, np.random.default_rng(2), steps=200)
    features = StateTokenizer(spec)(qpos, qvel * 10)
    normalizer = Normalizer.fit(spec, features)
    out = normalizer(features)
    assert np.all(np.abs(out) <= normalizer.clip)
    np.testing.assert_array_equal(out[:, 1, :2], features[:, 1, :2])
    assert np.percentile(np.abs(out[:, 1, 2]), 99.5) == pytest.approx(1.0)
    assert Normalizer.from_dict(normalizer.to_dict()).scale.tolist() == normalizer.scale.tolist()
