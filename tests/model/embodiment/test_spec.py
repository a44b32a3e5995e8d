import pytest
from support.robots import hopper_with_long_foot, reacher

from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.model.embodiment.mjcf import MAX_MJCF_BYTES
from metacontroller.model.errors import InvalidInputError, InvalidMJCFError, UnsupportedEmbodimentError
from metacontroller.model.suite import EMBODIMENTS, embodiment_spec

# REFERENCE.md's per-embodiment token counts J (the global extras token included).
PAPER_TOKENS = {
    "acrobot": 2, "cartpole": 2, "cartpole_two": 3, "cheetah": 9, "ball_in_cup": 4, "hopper": 8,
    "pendulum": 1, "point_mass": 2, "reacher": 3, "reacher_three": 4, "reacher_four": 5, "walker": 9,
    "wolf": 15,
}  # fmt: skip


def test_every_paper_embodiment_is_in_the_suite():
    assert set(EMBODIMENTS) == set(PAPER_TOKENS)


@pytest.mark.parametrize("name", sorted(PAPER_TOKENS))
def test_token_count_matches_the_paper(name):
    spec = embodiment_spec(name)
    assert spec.num_tokens == PAPER_TOKENS[name]
    assert spec.actuated_mask.sum() == len({i for a in spec.actuators for i, m in enumerate(a.moment) if m})


@pytest.mark.parametrize("name", sorted(PAPER_TOKENS))
def test_json_round_trip(name):
    spec = embodiment_spec(name)
    assert EmbodimentSpec.from_json(spec.to_json()) == spec


def test_planar_roots_are_detected_from_the_model():
    walker = embodiment_spec("walker")
    invariant = [t.name for t in walker.tokens if t.translation_invariant]
    assert invariant == ["rootx"]
    assert not any(t.translation_invariant for t in embodiment_spec("cartpole").tokens)  # limited rail
    assert not any(t.translation_invariant for t in embodiment_spec("ball_in_cup").tokens)  # ball not carried


def test_mirrored_axes_are_canonicalized():
    walker = {t.name: t for t in embodiment_spec("walker").tokens}
    assert walker["right_hip"].axis == (0.0, 1.0, 0.0) and walker["right_hip"].sign == -1.0
    cheetah = {t.name: t for t in embodiment_spec("cheetah").tokens}
    assert cheetah["bthigh"].axis == (0.0, 1.0, 0.0) and cheetah["bthigh"].sign == 1.0


def test_tendon_actuators_map_onto_the_joints_they_move():
    spec = embodiment_spec("point_mass")
    assert [t.actuated for t in spec.tokens] == [True, True]
    assert [a.moment for a in spec.actuators] == [(0.1, 0.0), (0.0, 0.1)]


def test_id_ignores_formatting_but_not_content():
    xml = reacher(3)
    reformatted = xml.replace("><", ">\n  <").replace("<worldbody>", "<!-- a comment --><worldbody>")
    assert EmbodimentSpec.from_mjcf(xml).id == EmbodimentSpec.from_mjcf(reformatted).id
    assert EmbodimentSpec.from_mjcf(xml).id != EmbodimentSpec.from_mjcf(reacher(3, length=0.06)).id


def test_never_seen_five_link_reacher():
    spec = EmbodimentSpec.from_mjcf(reacher(5), extras_dim=2)
    assert spec.num_tokens == 6 and spec.nu == 5
    assert [t.kind for t in spec.tokens] == ["hinge"] * 5 + ["global"]


def test_never_seen_hopper_with_a_longer_foot():
    xml, assets = hopper_with_long_foot()
    spec = EmbodimentSpec.from_mjcf(xml, extras_dim=2, assets=assets)
    assert spec.num_tokens == 8 and spec.id != embodiment_spec("hopper").id


def _robot(
    joint: str = '<joint name="hinge" type="hinge" axis="0 1 0"/>', actuator: str = "", extra: str = ""
):
    actuator = actuator or '<motor joint="hinge" ctrlrange="-1 1"/>'
    return (
        f'<mujoco>{extra}<worldbody><body name="link">{joint}'
        '<geom type="capsule" size=".1" fromto="0 0 0 0 0 1"/>'
        f'<site name="tip" pos="0 0 1"/></body><site name="anchor" pos="0 0 2"/></worldbody>'
        f"<actuator>{actuator}</actuator></mujoco>"
    )


@pytest.mark.parametrize(
    ("xml", "error", "message"),
    [
        ("<mujoco><worldbody>", InvalidMJCFError, "not well-formed XML"),
        ("<robot/>", InvalidMJCFError, "root element must be <mujoco>"),
        ("<mujoco><worldbody><bogus/></worldbody></mujoco>", InvalidMJCFError, "MuJoCo rejected the MJCF"),
        ('<mujoco><include file="/etc/passwd"/></mujoco>', InvalidMJCFError, "/etc/passwd"),
        ('<mujoco><asset><mesh name="m" file="arm.stl"/></asset></mujoco>', InvalidMJCFError, "arm.stl"),
        ('<!DOCTYPE x [<!ENTITY a "b">]><mujoco/>', InvalidMJCFError, "DOCTYPE"),
        ("<mujoco>" + " " * MAX_MJCF_BYTES + "</mujoco>", InvalidMJCFError, "the limit is"),
        (b"\xff\xfe<mujoco/>", InvalidMJCFError, "not UTF-8"),
        (_robot('<joint name="shoulder" type="ball"/>', "<motor joint='shoulder' gear='1 0 0 0 0 0' ctrlrange='-1 1'/>"),  # noqa: E501
         UnsupportedEmbodimentError, "joint 'shoulder' is a ball joint"),
        ('<mujoco><worldbody><body><freejoint name="root"/><geom size=".1"/><body><joint name="hinge"/>'
         '<geom size=".1"/></body></body></worldbody><actuator><motor joint="hinge" ctrlrange="-1 1"/>'
         "</actuator></mujoco>",
         UnsupportedEmbodimentError, "joint 'root' is a free joint"),
        (_robot(actuator='<motor name="push" site="tip" ctrlrange="-1 1"/>'),
         UnsupportedEmbodimentError, "actuator 'push' uses a site transmission"),
        (_robot(actuator='<motor name="pull" tendon="rope" ctrlrange="-1 1"/>',
                extra='<tendon><spatial name="rope"><site site="anchor"/><site site="tip"/></spatial></tendon>'),  # noqa: E501
         UnsupportedEmbodimentError, "spatial tendon 'rope'"),
        (_robot(actuator='<motor name="free" joint="hinge"/>'), UnsupportedEmbodimentError,
         "actuator 'free' has no ctrlrange"),
        ('<mujoco><worldbody><body><joint type="hinge"/><geom size=".1"/></body></worldbody></mujoco>',
         UnsupportedEmbodimentError, "no actuated"),
        (_robot(extra='<asset><texture name="t" type="2d" builtin="flat" width="5000" height="5000"/>'
                      "</asset>"), InvalidMJCFError, "compiles to a model of 72 MiB"),
        (_robot(extra='<size memory="1G"/>'), InvalidMJCFError, "<size memory> asks for 1024 MiB"),
    ],
    ids=["unclosed", "not-mujoco", "schema", "include", "mesh-file", "doctype", "oversized", "not-utf8",
         "ball", "free", "site", "spatial-tendon", "no-ctrlrange", "no-actuators", "huge-model",
         "huge-arena"],
)  # fmt: skip
def test_bad_mjcf_gets_a_typed_error_naming_the_fault(xml, error, message):
    with pytest.raises(error) as raised:
        EmbodimentSpec.from_mjcf(xml)
    assert message in raised.value.message


def test_too_many_extras_is_refused():
    with pytest.raises(InvalidInputError, match="extras_dim must be in"):
        EmbodimentSpec.from_mjcf(reacher(2), extras_dim=4)


def test_extras_size_is_part_of_the_identity():
    assert EmbodimentSpec.from_mjcf(reacher(2)).id != EmbodimentSpec.from_mjcf(reacher(2), extras_dim=2).id
