"""MJCF robots the suite has never seen, written by the tests (no new code may be needed for them)."""

from dm_control.suite import hopper


def reacher(links: int, length: float = 0.05) -> str:
    """A planar reacher with `links` links, written from scratch."""
    body = ""
    for i in reversed(range(links)):
        limit = "" if i == 0 else ' limited="true" range="-90 90"'
        inner = body or f'<body name="finger" pos="{length} 0 0"><geom type="sphere" size=".01"/></body>'
        body = (
            f'<body name="link{i}" pos="{0 if i == 0 else length} 0 .01">'
            f'<joint name="j{i}" type="hinge" axis="0 0 1"{limit}/>'
            f'<geom type="capsule" fromto="0 0 0 {length} 0 0" size=".01"/>{inner}</body>'
        )
    motors = "".join(f'<motor joint="j{i}" gear=".05" ctrlrange="-1 1"/>' for i in range(links))
    return (
        f'<mujoco model="reacher{links}"><worldbody>{body}</worldbody><actuator>{motors}</actuator></mujoco>'
    )


def hopper_with_long_foot(scale: float = 1.5) -> tuple[str, dict]:
    """dm_control's hopper with its foot stretched by `scale` (the paper's embodiment-variation study)."""
    xml, assets = hopper.get_model_and_assets()
    text = xml.decode()
    old = 'fromto="-.08 0 0 .17 0 0"'
    assert old in text, "dm_control's hopper.xml changed; update this test robot"
    return text.replace(old, f'fromto="{-0.08 * scale:.3f} 0 0 {0.17 * scale:.3f} 0 0"'), assets


def coupled_tendon_robot() -> str:
    """Two slide joints driven only through two fixed tendons that mix them (sum and difference)."""
    joints = "".join(
        f'<body name="b{i}"><joint name="s{i}" type="slide" axis="{a}" range="-1 1"/>'
        '<geom size=".05"/></body>'
        for i, a in enumerate(("1 0 0", "0 1 0"))
    )
    tendons = (
        '<fixed name="sum"><joint joint="s0" coef="1"/><joint joint="s1" coef="1"/></fixed>'
        '<fixed name="diff"><joint joint="s0" coef="1"/><joint joint="s1" coef="-1"/></fixed>'
    )
    motors = (
        '<motor tendon="sum" gear="2" ctrlrange="-1 1"/><motor tendon="diff" gear="1" ctrlrange="-.5 .5"/>'
    )
    return (
        f"<mujoco><worldbody>{joints}</worldbody><tendon>{tendons}</tendon>"
        f"<actuator>{motors}</actuator></mujoco>"
    )


def spatial_arm() -> str:
    """A 3-D arm no suite robot resembles: tilted bodies, a body without joints between two hinges, two hinges
    and a slide on one body, a hinge with a reference angle, and a second branch."""
    return """<mujoco model="spatial_arm"><worldbody>
  <body name="base" pos="0 0 .5" euler="10 20 30">
    <joint name="yaw" type="hinge" axis="0 0 1"/><joint name="lift" type="slide" axis="0 0 1" range="-.1 .1"/>
    <joint name="pitch" type="hinge" axis="0 1 0" ref="15"/><geom size=".05"/>
    <body name="bracket" pos=".1 0 0" quat=".9 .1 .3 .2"><geom size=".03"/>
      <body name="forearm" pos=".1 0 0" euler="0 45 0">
        <joint name="roll" type="hinge" axis="1 1 0"/><geom type="capsule" fromto="0 0 0 .2 0 0" size=".02"/>
        <body name="hand" pos=".2 0 0">
          <joint name="wrist" type="hinge" axis="0 0 1"/><geom size=".02"/>
        </body>
      </body>
    </body>
    <body name="tail" pos="-.1 0 0" euler="90 0 0">
      <joint name="wag" type="hinge" axis="0 1 0"/><geom size=".02"/>
    </body>
  </body></worldbody>
  <actuator><motor joint="yaw" ctrlrange="-1 1"/><motor joint="roll" ctrlrange="-1 1"/></actuator></mujoco>"""
