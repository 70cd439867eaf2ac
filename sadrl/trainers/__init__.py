"""Training entry points: python -m sadrl.trainers.a2c, .ppo, .dqn, .qrdqn."""
