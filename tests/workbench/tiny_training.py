"""TD3 settings small enough that a toy run trains in seconds: the runs the page's tests open."""

TINY_TRAINING = {
    "num_envs": 8, "batch_size": 64, "gradient_steps": 1, "buffer_size": 10_000, "actor_hidden": (32,),
    "critic_hidden": (32,), "eval_interval": 10, "eval_episodes": 4, "learning_starts": 2, "checkpoint_interval": 10,
}  # fmt: skip
