"""TensorDict modules of the hierarchical policy: options, decisions, pilot, shield, networks, baselines."""
