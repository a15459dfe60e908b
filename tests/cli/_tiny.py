"""The tiny training the CLI tests run: seconds, not minutes, and every record still written."""

TINY = [
    "--set=learner.batch_size=32",
    "--set=learner.replay.capacity=2000",
    "--set=learner.replay.recent=8",
    "--set=learner.hidden=16",
    "--set=learning_starts=64",
    "--set=update_every=10",
    "--set=eval_every=5",
    "--set=checkpoint_every=10",
    "--set=tensorboard=false",
    "--no-progress",
]
