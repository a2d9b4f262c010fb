# HACMan (Zhou et al., CoRL 2023), the paper's RL baseline, on our planar push tasks:
# components.rl.config.HACManConfig documents every key; values from HACMan's public code
# where they apply (TD3 variant, temperature, epsilon-greedy, learning starts, episode length),
# the planar choices where they had to differ (docs/reproduction/hacman.md).
points_per_side: 9        # 4 x 9 = 36 candidate contact points (side, offset) on the footprint
batch_size: 64
learning_rate: 1.0e-4
gamma: 0.99
tau: 0.005
actor_update_interval: 4
target_update_interval: 4
target_noise: 0.2
target_noise_clip: 0.5
updates_per_interaction: 2.0   # HACMan: 40 gradient steps per step of 20 environments
temperature: 0.1
egreedy: 0.1
motion_noise: 0.1        # not HACMan's: see HACManConfig
learning_starts: 10000
q_min: -20.0
q_max: 0.0
encoder: [64, 128]
hidden: [128, 128, 128]
buffer_size: 100000
max_pushes: 10
eval_every: 5000
eval_problems: 100
problem_seed: 0
checkpoint_every: 1000
envs: 2
scene:
  obstacle_x: [0.3, 0.6]
  obstacle_y: [-0.3, 0.3]
  gap: 0.02
