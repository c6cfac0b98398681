"""Learning agents: PPO with stock Gaussian noise or with TAAS, training runs and evaluation."""
