"""The batched trainer: S independent PPO agents in one network with a leading agent axis (issue 11).

A planar run costs little arithmetic (a 64-unit network on a 4-joint arm); what costs is the
per-operation overhead of Python and torch, which one-run-per-process pays once per seed.
Here every tensor carries a leading axis of S agents (PureJaxRL's many-seeds idea), so the
overhead is paid once for the group. Environments: planar reaching and both TIAGo tasks
(:data:`GROUP_BUILDERS`; issue 9), whatever the task's observation and hyperparameters.

The package, one concern per module, each importing only those above it:

* :mod:`~taskexp.trainers.batched.envs`: the group's vector environment (agent s's copies are
  exactly ``make_vec_env``'s for its seed);
* :mod:`~taskexp.trainers.batched.groups`: who trains together (:func:`group_key`, :func:`plan_groups`);
* :mod:`~taskexp.trainers.batched.heads`: the action distributions (``ppo``: :class:`GaussianHead`;
  ``taas``: :class:`TaskSpaceHead`, with :func:`task_kinematics`; ``tsb``: :class:`BiasedGaussianHead`;
  ``colored``: :class:`ColoredGaussianHead`, the Gaussian sampled with per-agent colored noise);
* :mod:`~taskexp.trainers.batched.policy`: the stacked actor-critics (:class:`BatchedPolicy`) and the
  agents' random streams (:func:`agent_generator`);
* :mod:`~taskexp.trainers.batched.ppo`: PPO itself, top to bottom as CleanRL's
  ``ppo_continuous_action.py``: rollout, GAE, update (the loss:
  :func:`~taskexp.methods.ppo_objective.ppo_loss`, shared with TSB);
* :mod:`~taskexp.trainers.batched.statistics`: SB3's ``train/*`` scalars (``--tensorboard``);
* :mod:`~taskexp.trainers.batched.run`: the group (:class:`BatchedPPO`: environments, streams,
  evaluations) and the SB3 trainer's schedule (:func:`train_group`).

**Per agent**, as with one SB3 run per seed: the parameters (networks of Table A.8, weights and
biases uniform in ±``init_uniform``, action-net bias 0, log-std parameterisation), the trial,
the initialisation, noise and minibatch streams (one ``torch.Generator`` each, derived from the
seed), the advantage normalisation, the gradient clipping and the evaluation stream
(seed + :data:`~taskexp.trainers.EVAL_SEED_OFFSET`, plus the step count for curve points).
Shared: the environment object, the tensors and one Adam over the stacked parameters (Adam is
element-wise, so it is one Adam per agent). A seed's result therefore does not depend on which
seeds share its group (tested). Evaluations (:meth:`BatchedPPO.evaluation_env`): where a run
keeps one trial (reaching) on the training copies themselves, restarted afterwards; where goals
change every episode (shelf) on copies of their own, seeded as the SB3 trainer's.
"""

from taskexp.trainers.batched.envs import GROUP_BUILDERS, get_group_env
from taskexp.trainers.batched.groups import GROUP_SIZE, PER_AGENT_FIELDS, PYBULLET_WORLD_MIB, check_group, \
    group_key, group_size, plan_groups
from taskexp.trainers.batched.heads import BiasedGaussianHead, BiasEpisodes, ColoredGaussianHead, GaussianHead, \
    TaskSpaceHead, make_head, task_kinematics
from taskexp.trainers.batched.policy import STREAMS, BatchedPolicy, StackedMLP, agent_generator
from taskexp.trainers.batched.ppo import ADAM_EPS, VALUE_COEFFICIENT, Batch, Rollout, clip_grad_norms_, \
    collect_rollout, make_optimizer, ppo_update, returns_and_advantages
from taskexp.trainers.batched.run import MMAP_THRESHOLD, TRIM_THRESHOLD, BatchedPPO, train_group, tune_malloc
from taskexp.trainers.batched.statistics import record_minibatch, update_statistics

__all__ = [
    "ADAM_EPS", "GROUP_BUILDERS", "GROUP_SIZE", "MMAP_THRESHOLD", "PER_AGENT_FIELDS", "PYBULLET_WORLD_MIB",
    "STREAMS", "TRIM_THRESHOLD", "VALUE_COEFFICIENT", "Batch", "BatchedPPO", "BatchedPolicy", "BiasEpisodes",
    "BiasedGaussianHead", "ColoredGaussianHead", "GaussianHead",
    "Rollout", "StackedMLP", "TaskSpaceHead", "agent_generator", "check_group", "clip_grad_norms_",
    "collect_rollout", "get_group_env", "group_key", "group_size", "make_head", "make_optimizer", "plan_groups",
    "ppo_update", "record_minibatch", "returns_and_advantages", "task_kinematics", "train_group", "tune_malloc",
    "update_statistics",
]
