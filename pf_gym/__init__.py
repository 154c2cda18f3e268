"""pf_gym: Gymnasium environments for pose-following with dual quaternions.

Importing the package registers the environment ids; nothing is compiled or
built until an environment is made.
"""

from gymnasium.envs.registration import register

__version__ = "0.1.0"

register(
    id="pf_gym/PoseFollowing-v0",
    entry_point="pf_gym.envs.pose_following:PoseFollowingEnv",
    vector_entry_point="pf_gym.envs.vector:PoseFollowingVectorEnv",
    max_episode_steps=120_000,  # max_time (120 s) / dt (1e-3 s) of the defaults
)

register(
    id="pf_gym/ThetaPolicy-v0",
    entry_point="pf_gym.envs.theta_policy:ThetaPolicyEnv",
)
