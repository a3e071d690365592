"""The deepbuilder agent: Gymnasium envs, reward shaping, SAC/TD3 training, evaluation and plots."""
