"""A teacher for goal-conditioned tasks that judges what a person watching sees: how close the
thing to be moved (the gripper, a box) comes to the goal marker in each clip.

Gymnasium-Robotics' tasks (and any env with the same convention) give ``achieved_goal`` and
``desired_goal`` as parts of a ``Dict`` observation; a segment keeps them in its flat rows, and
the env's :class:`~rlhp.core.layout.ObsLayout` says where. The clip whose thing stays closer to
the goal on average wins; clips within :data:`SAME_WITHIN` of each other (1 cm on the Fetch
arm's scale) are judged equal, as a person could not tell them apart.

Use it as ``--teacher python:rlhp.feedback.goals:fetch_reach`` (or ``fetch_push``), or build one
for an env of your own with ``CloserToGoal("MyEnv-v0")``.
"""

from __future__ import annotations

import numpy as np

from rlhp.core.layout import ObsLayout
from rlhp.core.segments import Segment

SAME_WITHIN = 0.01


class CloserToGoal:
    """A two-clip teacher (``f(left, right)``, positive for left) for goal-conditioned envs."""

    def __init__(self, env_id: str, same_within: float = SAME_WITHIN) -> None:
        self.env_id = env_id
        self.same_within = same_within
        self._layout: ObsLayout | None = None

    def layout(self) -> ObsLayout:
        if self._layout is None:
            from rlhp.envs.presets import get_preset  # the env is made once, when first needed

            env = get_preset(self.env_id).make_env()
            try:
                layout = ObsLayout.of(env.observation_space)
            finally:
                env.close()
            keys = {p.key for p in layout.parts} if layout is not None else set()
            if layout is None or not {"achieved_goal", "desired_goal"} <= keys:
                raise ValueError(f"{self.env_id} has no achieved_goal and desired_goal parts")
            self._layout = layout
        return self._layout

    def distance(self, segment: Segment) -> float:
        """The mean distance of the achieved goal to the desired one over the clip."""
        parts = self.layout().unflatten(segment.obs)
        gap = np.asarray(parts["achieved_goal"]) - np.asarray(parts["desired_goal"])
        return float(np.mean(np.linalg.norm(gap, axis=-1)))

    def __call__(self, left: Segment, right: Segment) -> float:
        d = self.distance(right) - self.distance(left)  # > 0: left ends up closer
        return 0.0 if abs(d) < self.same_within else d


fetch_reach = CloserToGoal("FetchReachDense-v4")
fetch_push = CloserToGoal("FetchPushDense-v4")
