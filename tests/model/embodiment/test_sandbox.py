"""Uploads that would exhaust the server compile in a child process and fail there, with the limit named."""

import pytest

from metacontroller.model.embodiment.sandbox import CompileLimits, check_compiles_within
from metacontroller.model.errors import InvalidMJCFError
from metacontroller.model.suite import embodiment_spec

ROBOT = ('<worldbody><body><joint name="j" type="hinge"/><geom size=".1"/></body>{}</worldbody>'
         '<actuator><motor joint="j" ctrlrange="-1 1"/></actuator>')  # fmt: skip
# 40,000 x 40,000 floats: 6.4 GB, in a few hundred bytes.
HEIGHT_FIELD = ('<mujoco><asset><hfield name="h" nrow="40000" ncol="40000" size="1 1 1 1"/></asset>'
                + ROBOT.format('<geom type="hfield" hfield="h"/>') + "</mujoco>")  # fmt: skip
REPLICATED = ("<mujoco>" + ROBOT.format('<replicate count="20000" offset=".1 0 0"><body><geom size=".1"/>'
                                        "</body></replicate>") + "</mujoco>")  # fmt: skip


def test_a_robot_of_the_suite_compiles_within_the_limits():
    check_compiles_within(embodiment_spec("hopper").mjcf, CompileLimits())


@pytest.mark.parametrize(
    ("xml", "limits", "message"),
    [
        (HEIGHT_FIELD, CompileLimits(), "did not compile within 2 GiB of memory"),
        (REPLICATED, CompileLimits(seconds=3), "did not compile within 3 s"),
        ("<mujoco>" + ROBOT.format("<bogus/>") + "</mujoco>", CompileLimits(), "MuJoCo rejected the MJCF"),
    ],
    ids=["memory", "time", "refused-in-the-child"],
)
def test_an_mjcf_beyond_the_limits_is_refused_naming_the_limit(xml, limits, message):
    with pytest.raises(InvalidMJCFError, match=message):
        check_compiles_within(xml, limits)
