# Residual PPO on the level detour base law: ppo_detour.yml with env_wrapper.detour
# {mode: level, margin: 20.0, slope: 0.7, smooth: 4.0, guard: 12.0}. The base law tracks the
# path reference point offset sideways round an obstacle (asv_gym.detour, "level"), level
# with p_d along the path, so a = 0 does not fall behind or run ahead of p_d on a detour
# (train/README.md, "A detour reference level with the path reference"; the geometry chosen
# with a = 0 on a validation suite).
#   python -m train --hyperparams-file train/hyperparams/ppo_detour_level.yml --log-dir runs/level
ASVFerry-v0:
  n_envs: 4
  n_timesteps: 1000000   # seed 0: 2,031 s on an overloaded machine (~550 s at the shipped rate)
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
    robust: full+lag       # the shield's barrier: full-mismatch term + thrust lag (0 collisions)
    action_repeat: 10      # one decision per 0.1 s; the shield still filters every 0.01 s
    actions: residual      # body force (X, Y, N) added to a PID tracking law's, per decision
    residual_base: detour  # the law tracks the detoured reference round a blocking obstacle
    detour: {mode: level, margin: 20.0, slope: 0.7, smooth: 4.0, guard: 12.0}  # DetourParams
    obstacles: 3           # obstacles per training episode, each placed by the randomisation
    episode_seconds: 420   # the whole path, so the progress feature covers [0, 1]
    max_cross_track: 40.0  # m: end hopeless episodes early
    intervention_penalty: 0.0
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
