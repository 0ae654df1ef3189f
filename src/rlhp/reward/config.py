"""How the reward model is fitted (paper §2.2.3 and A.1): the settings of :mod:`rlhp.reward`."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rlhp.core.errors import RlhpError
from rlhp.core.options import at_least, fixed

# What r̂ may see (RewardFitConfig.inputs; None: the paper's choice for the space).
REWARD_INPUTS = ("obs", "obs+action")
# r̂'s last layer: nothing after it (the paper) or tanh (PEBBLE's).
REWARD_OUTPUTS = ("linear", "tanh")


@dataclass
class RewardFitConfig:
    """Reward fitting (paper §2.2.3 and A.1)."""

    ensemble_size: int = 3
    hidden: tuple[int, ...] = fixed(
        (64, 64),
        "r̂'s hidden layers on vector observations",
        flag="--reward-hidden",
        kind="widths",
        metavar="W,W,...",
        default_text="64,64 (the paper's; pebble 128,128,128)",
    )
    leaky_relu_slope: float = 0.01
    dropout: float = 0.0
    bootstrap: bool = True
    # Paper §2.2.3: "a fraction of 1/e of the data is held out to be used as a validation set".
    val_fraction: float = 0.36787944117144233
    # Paper §2.2.3: a 10% chance that the human responds uniformly at random.
    random_answer_prob: float = 0.1
    l2_init: float = 1e-3
    adaptive_l2: bool = True
    # Paper §2.2.3: keep validation loss between 1.1 and 1.5 times training loss.
    l2_band: tuple[float, float] = (1.1, 1.5)
    lr: float = 3e-4
    batch_size: int = 64
    # Pairs per forward pass within a minibatch (gradients summed over the pieces; the same
    # step, in less memory); None: the whole minibatch at once.
    micro_batch: int | None = None
    epochs_per_fit: int = 30
    # Caps one round's gradient steps, so a fit costs the same with 50 labels or 5,000.
    max_steps_per_fit: int = 150
    pretrain_epochs: int = fixed(
        200,
        "epochs of reward pre-training on the first labels",
        kind="int",
        default_text="200, the paper's (MinAtar 50)",
    )
    loss: str = "bradley-terry"  # or "target": MSE on the true segment return (ablation)
    # The MLP's output: "linear" (the paper) or "tanh" (PEBBLE).
    output: str = fixed(
        "linear",
        "r̂'s last layer: linear (the paper's) or tanh, bounded (PEBBLE's)",
        flag="--reward-output",
        choices=REWARD_OUTPUTS,
        strict=True,
    )
    # What r̂ sees: "obs+action" or "obs"; None: the paper's choice for the space, obs ‖ action
    # on MuJoCo (A.1) and the frames alone on Atari (A.2) and MinAtar.
    inputs: str | None = fixed(
        None,
        "what r̂ sees (on frames a discrete action is given as one-hot planes)",
        flag="--reward-inputs",
        choices=REWARD_INPUTS,
        strict=True,
        default_text="the paper's: obs+action on MuJoCo, the frames alone on Atari and MinAtar",
    )
    # With several labellers, each answer's ε is its labeller's estimated error rate
    # (rlhp.reward.reliability); False keeps the one ε above for everyone (--equal-labellers).
    labeller_weights: bool = fixed(
        True,
        "trust every labeller alike (the paper's ε for all answers) instead of "
        "weighting each by their estimated error rate",
        flag="--equal-labellers",
        kind="switch",
        set_to=False,
        default_text="weighted",
    )

    # The agent's r̂: the members' mean less this many of their standard deviations, so that a
    # policy gains nothing from steps where the ensemble disagrees (0: the paper's mean). Its
    # mean is then below 0 by λ × the mean spread; one member has no spread.
    pessimism: float = fixed(
        0.0,
        "the agent's r̂ is the ensemble's mean less this many of its members' standard "
        "deviations (0: the mean, the paper's)",
        flag="--reward-pessimism",
        kind="float",
        metavar="λ",
    )

    def validate(self) -> None:
        """Raise RlhpError on settings that cannot work."""
        at_least("pretrain-epochs", self.pretrain_epochs, 1)
        if not (math.isfinite(self.pessimism) and self.pessimism >= 0):
            raise RlhpError(f"reward pessimism must be 0 or more, got {self.pessimism}")
        if self.micro_batch is not None and self.micro_batch < 1:
            raise RlhpError(f"micro_batch must be positive, got {self.micro_batch}")
        if self.inputs is not None and self.inputs not in REWARD_INPUTS:
            raise RlhpError(f"unknown reward inputs {self.inputs!r}; choose obs or obs+action")
        if self.output not in REWARD_OUTPUTS:
            raise RlhpError(f"unknown reward output {self.output!r}; choose linear or tanh")
        if not self.hidden or min(self.hidden) < 1:
            raise RlhpError(f"reward hidden layers must be positive widths, got {self.hidden}")
