"""Layer 1, the algorithm.

Feedback spaces, the feedback protocol, actions, buffers, models, learners, selection,
exploration, checkpoints, the teaching wrappers' base and :class:`~tips_gym.TIPSWrapper`.
"""
