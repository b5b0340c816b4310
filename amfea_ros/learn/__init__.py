"""Evolution guided by a learned critic (evolutionary RL, in torch): the replay buffer of a run's training
transitions, the agents, and what connects them to a search. Importing this package imports no torch."""
