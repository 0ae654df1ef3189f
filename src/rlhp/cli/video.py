"""``rlhp video``: the command line of :mod:`rlhp.loop.videos`."""

from __future__ import annotations

import argparse
from pathlib import Path

from rlhp.cli.args import add_run_arguments, compute_as_a_run
from rlhp.core.errors import RlhpError
from rlhp.core.rng import fresh_seed
from rlhp.loop.videos import (
    GIF_SECONDS,
    GIF_WIDTH,
    FrameSink,
    GifSink,
    Mp4Sink,
    prepare_rendering,
    record,
)
from rlhp.readers.api import find_checkpoint, load, open_run
from rlhp.store.rundir import RunDir


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp video`` to the CLI."""
    p = subparsers.add_parser(
        "video",
        help="render a run's policy to an MP4 (or a GIF), with the true reward and r̂",
        description=(
            "Play RUN_DIR's policy (its newest checkpoint, or --checkpoint STEP) as its evaluations do "
            "in the env's own renderer and write an MP4 with the true reward and, where the run "
            "learned one, r̂ per step under the frames. Default: one episode, to "
            "RUN_DIR/videos/policy-step-N.mp4. A task judged by ear (the melody) also gets its "
            "sound, a WAV beside the MP4 (or alone: --out FILE.wav)."
        ),
    )
    add_run_arguments(p)
    p.add_argument("--episodes", type=int, default=None, help="episodes (default: 1)")
    p.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="length at real time (with --episodes: whichever ends first)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="episode k starts from SEED + k (default: rlhp evaluate's seeds)",
    )
    p.add_argument("--out", default=None, metavar="FILE", help="output file")
    p.add_argument(
        "--gif",
        action="store_true",
        help=f"a small looping GIF ({GIF_WIDTH} px wide, {GIF_SECONDS:g} s by default)",
    )
    p.set_defaults(func=_video_command)


def _video_command(args: argparse.Namespace) -> int:
    if args.episodes is not None and args.episodes < 1:
        raise RlhpError(f"--episodes must be positive, got {args.episodes}")
    if args.seconds is not None and not args.seconds > 0:
        raise RlhpError(f"--seconds must be positive, got {args.seconds}")
    gif = args.gif or (args.out is not None and args.out.lower().endswith(".gif"))
    seconds = args.seconds
    if gif and seconds is None and args.episodes is None:
        seconds = GIF_SECONDS
    find_checkpoint(open_run(args.run_dir)[0].root, args.checkpoint)  # bad input first
    prepare_rendering()
    compute_as_a_run()
    run = load(args.run_dir, args.checkpoint, trust=args.trust)
    suffix = ".gif" if gif else ".mp4"
    default = RunDir(args.run_dir).videos / f"policy-{run.checkpoint.name}{suffix}"
    out = Path(args.out) if args.out else default
    sound_only = out.suffix.lower() == ".wav"  # a task judged by ear: its sound alone
    if sound_only:
        env = run.preset.make_env()
        heard_task = callable(getattr(env.unwrapped, "render_sound", None))
        env.close()
        if not heard_task:
            raise RlhpError(f"{run.preset.env_id} renders no sound; write an .mp4 or a .gif")
    sink: FrameSink = GifSink(out) if gif else Mp4Sink(out)
    seed = fresh_seed(run.config.seed) if args.seed is None else args.seed
    reward_fn = run.reward_model.predict if run.reward_model is not None else None
    rec = record(run.preset, run, [] if sound_only else [sink], reward_fn, args.episodes, seconds,
                 seed)  # fmt: skip
    frames = sink.frames if isinstance(sink, GifSink) else rec.frames
    if rec.sound is not None:
        heard = out if sound_only else out.with_suffix(".wav")
        rec.write_sound(heard)
        print(f"wrote {heard}: {len(rec.sound) / rec.sample_rate:.1f} s of sound")
    true = ", ".join(f"{r:.1f}" for r in rec.true_returns)
    learned = ""
    if rec.learned_returns is not None:
        learned = "; r̂ " + ", ".join(f"{r:.1f}" for r in rec.learned_returns)
    if sound_only:
        return 0
    print(
        f"wrote {out}: {frames} frames ({rec.seconds:.1f} s of {run.preset.env_id} at "
        f"{rec.fps:g} steps/s, checkpoint {run.checkpoint.name}); true return {true}{learned}"
    )
    return 0
