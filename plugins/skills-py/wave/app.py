"""The `wave` skill component, written in Python.

It serves one action node per arm the scene enables, `<arm>-arm-wave`:
raise the arm to a waving pose, swing the wrist twice, and return home.
The nodes have no precondition and no delta; they are outside the
semantic planning vocabulary. A scene enables the example with its
plugin setting `[plugins.wave] arms = "left, right"`; without it the
component serves nothing (so the bundled kitchen keeps its published
graph).

Built with componentize-py against the platform's WIT (`wit/`, world
`momastage:platform/skill@0.1.0`); `cargo xtask build` does it. The
cases in `cases.toml` run it against the host's mock robot:
`momastage-host test plugins/wave.wasm plugins/skills-py/wave/cases.toml`.
"""

from componentize_py_types import Err, Ok
from wit_world import exports
from wit_world.exports import skill_plugin
from wit_world.imports import arm, errors, log, types

# The raised pose and the two wrist positions of the swing, radians.
RAISED = [0.0, 0.8, -0.6, 0.0, 0.4, 0.0]
SWING = [0.6, -0.6]
WRIST = 5
SPEED = 0.3
# Each motion must settle within this, milliseconds.
SETTLE_MS = 6_000

SUFFIX = "-arm-wave"


def _node(arm_name: str) -> types.SkillNode:
    return types.SkillNode(
        id=f"{arm_name}{SUFFIX}",
        kind=types.SkillKind.ACTION,
        description=f"wave the {arm_name} arm",
        parameters=[],
        precondition=types.Precondition(
            region=types.RegionCondition_Any(),
            grippers=[],
            flags=[],
            objects_here=[],
        ),
        delta=types.Delta(region=None, grippers=[], flags=[]),
        time_budget_ms=30_000,
        successors=None,
    )


def _failure(error: errors.CapabilityError, doing: str) -> types.Failure:
    """The failure a capability error becomes, in the platform's taxonomy."""
    kinds = {
        errors.CapabilityError_Timeout: types.FailureKind.TIMEOUT,
        errors.CapabilityError_ForceLimit: types.FailureKind.FORCE_LIMIT,
        errors.CapabilityError_Cancelled: types.FailureKind.CANCELLED,
        errors.CapabilityError_Refused: types.FailureKind.BLOCKED,
    }
    kind = kinds.get(type(error), types.FailureKind.OTHER)
    detail = getattr(error, "value", None)
    message = f"{doing}: {detail}" if detail else f"{doing}: {type(error).__name__.split('_')[-1].lower()}"
    return types.Failure(kind=kind, message=message, observed=[])


def _move(arm_name: str, positions: list[float]) -> arm.ArmState:
    arm.move_joints(arm_name, positions, SPEED)
    return arm.wait(arm_name, SETTLE_MS)


class SkillPlugin(exports.SkillPlugin):
    def describe(self, scene: skill_plugin.SceneContext) -> skill_plugin.Description:
        setting = next((s.value for s in scene.settings if s.key == "arms"), "")
        arms = [a.strip() for a in setting.split(",") if a.strip()]
        # Arms are named after their grippers on every supported embodiment.
        unknown = [a for a in arms if a not in scene.grippers]
        if unknown:
            raise Err(f"arms: {', '.join(unknown)} not an arm of the embodiment")
        return skill_plugin.Description(
            plugin=skill_plugin.PluginInfo(
                name="momastage-skill-wave",
                version="0.1.0",
                description="Wave an arm (an example skill written in Python)",
            ),
            nodes=[_node(a) for a in arms],
        )

    def execute(self, node: str, args: list[types.Argument]):
        if not node.endswith(SUFFIX):
            return Err(types.Failure(types.FailureKind.OTHER, f"{node} is not a wave node", []))
        arm_name = node[: -len(SUFFIX)]
        step = "raising the arm"
        try:
            _move(arm_name, RAISED)
            for angle in SWING:
                step = "swinging the wrist"
                pose = list(RAISED)
                pose[WRIST] = angle
                _move(arm_name, pose)
            step = "returning home"
            arm.move_home(arm_name, SPEED)
            state = arm.wait(arm_name, SETTLE_MS)
        except Err as e:
            return Err(_failure(e.value, f"{arm_name} arm, {step}"))
        if state.moving:
            return Err(types.Failure(types.FailureKind.TIMEOUT, f"{arm_name} arm still moving", []))
        log.log(log.Level.INFO, f"{node}: waved")
        observed = [
            types.Measurement(name=f"{arm_name}-joint-{i + 1}", value=q, unit="rad")
            for i, q in enumerate(state.positions)
        ]
        return Ok(types.SuccessReport(message=f"{arm_name} arm waved", observed=observed))
