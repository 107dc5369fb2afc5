# Plain PPO with the collision cost in the reward (fixed weight), unshielded: the baseline a
# user would pick instead of the shield. The ppo.yml settings (same env, budget and seeds), no
# shield, and env_wrapper.cost_penalty: the reward loses cost_penalty per physics step (0.01 s)
# with some obstacle distance d_j < 0 (train.cost.CostPenalty; an agent step's reward is at most ~3).
#   python -m train --hyperparams-file train/hyperparams/ppo_cost.yml --log-dir runs/ppo_cost
ASVFerry-v0:
  n_envs: 4
  n_timesteps: 2200000   # 20 min on 2 cores (the shipped agent: 1,219 s)
  policy: MlpPolicy
  n_steps: 1024          # per env: 4 x 1024 = 4096 agent steps (410 s of ferry time) a rollout
  batch_size: 256
  n_epochs: 10
  gamma: 0.995           # 200 decisions = 20 s horizon: a detour pays off beyond 10 s
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  clip_range: 0.2
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -1.0
  env_wrapper:
    robust: null           # no shield: the method itself has to avoid the obstacles
    cost_penalty: 1.0      # reward per physics step in collision (not tuned)
    action_repeat: 10      # one decision per 0.1 s; the shield still filters every 0.01 s
    actions: residual      # body force (X, Y, N) added to a PID tracking law's, per decision
    obstacles: 3           # obstacles per training episode, each placed by the randomisation
    episode_seconds: 420   # the whole path, so the progress feature covers [0, 1]
    max_cross_track: 40.0  # m: end hopeless episodes early
    shield_report: false   # training infos without the per-step shield report (info["safety"] kept)
    reward_scale: null     # null: 1 / action_repeat (mean physics-step reward)
    tracking_bonus: 1.0    # training-only shaping: + 1.0 max(0, 1 - |p - p_d| / 50 m)
    tracking_scale: 50.0
    randomization:
      beta_c_deg: [-180.0, 180.0]   # every current direction
      U_c: [0.0, 1.1]               # every speed up to the bound U_c_hat
      obstacle_s: [60.0, 380.0]     # m along the path
      obstacle_offset: [-10.0, 10.0]  # m, + starboard
      start_position: 3.0           # m
      start_heading_deg: 10.0
