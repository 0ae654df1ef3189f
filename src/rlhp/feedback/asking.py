"""The asking step (paper §2.2.4), one for both modes.

``--sync`` calls it once a round, between the policy's rollouts; the labeller worker calls it in
its loop. Either way it turns the label schedule into queries over the recent segments, chosen
by the selector from the newest reward model, and has a synthetic or scripted teacher answer
them (people answer through the web page instead).
"""

from __future__ import annotations

from rlhp.feedback.queries import QueryMaker, answer_pending
from rlhp.feedback.schedule import LabelSchedule
from rlhp.feedback.teachers import Crowd, Teacher
from rlhp.reward import RewardModel
from rlhp.store import Store


class Asker:
    """Asks for the labels the schedule wants by now.

    Args:
        store: the run's store.
        maker: chooses and records queries.
        schedule: labels due by env step.
        labels_budget: the whole budget (due once the policy is done).
        pool_size: recent segments kept for queries; older unused ones are pruned.
        teacher: answers at once; ``None`` for people on the web page.
        ask_ahead: with people (``teacher`` ``None``), the unanswered queries kept for each
            person labelling now, asked ahead of the schedule up to the budget: a crowd takes a
            round's queries in seconds, and would then wait for the next round. 0: the
            schedule alone.
    """

    def __init__(
        self,
        store: Store,
        maker: QueryMaker,
        schedule: LabelSchedule,
        labels_budget: int,
        pool_size: int,
        teacher: Teacher | Crowd | None,
        ask_ahead: int = 0,
    ) -> None:
        self.store = store
        self.maker = maker
        self.schedule = schedule
        self.labels_budget = labels_budget
        self.pool_size = pool_size
        self.teacher = teacher
        self.ask_ahead = ask_ahead

    def due(self, env_step: int, final: bool = False) -> int:
        """Labels that should have been asked for by ``env_step`` (all of them when final)."""
        return self.labels_budget if final else self.schedule.due(env_step)

    def step(
        self, env_step: int, model: RewardModel | None, final: bool = False, min_batch: int = 1
    ) -> int:
        """Ask what is due (when at least ``min_batch`` queries are missing), have the teacher
        answer, and return how many labels are due."""
        due = self.due(env_step, final)
        # A query whose clips cannot be shown is asked again, as another (its labels never come).
        showable = self.store.count_showable_queries()
        missing = due - showable
        if self.teacher is None and self.ask_ahead > 0:
            people = self.store.people_labelling()
            short = self.ask_ahead * people - self.store.count_open_answers()
            if short > 0:  # people are waiting: top up by a batch at least
                missing = max(missing, min(self.labels_budget - showable, max(short, min_batch)))
                min_batch = 1
        if missing >= max(1, min_batch):
            self.maker.make_queries(missing, model, env_step)
            # Pruning keeps the newest pool_size segments, which are all the pool ever reads.
            self.store.prune_segments(keep_recent=self.pool_size)
        if self.teacher is not None:
            answer_pending(self.store, self.teacher)
        return due
