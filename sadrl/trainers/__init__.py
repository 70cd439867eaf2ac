"""Training entry points: ``python -m sadrl.trainers.a2c``, ``.ppo``, ``.dqn``, ``.qrdqn``.

Each trainer module has a ``main(cfg)`` that reads top to bottom; their configs are the frozen
dataclasses of :mod:`sadrl.trainers.config`, composed by Hydra from ``configs/trainers/``
(:func:`sadrl.trainers.compose.compose_config`).
"""
