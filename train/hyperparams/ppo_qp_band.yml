# Residual PPO on the unified CLF-CBF-QP with a dead zone at its base (train/README.md,
# "Keeping the agent at its base"): ppo_qp_residual.yml plus four changes chosen on the
# validation suite (20261218): exploration std 0.05 (log_std_init -3), the actor frozen for
# the first 50k agent steps (critic_warmup), a pull towards a = 0 in the training reward
# (action_penalty 5) and a dead zone of a tenth of the authority on each action component
# (qp_residual.deadband 0.1), so small network outputs are exactly the base.
#   python -m train --hyperparams-file train/hyperparams/ppo_qp_band.yml --log-dir runs/qp_band
ASVFerry-v0:
  n_envs: 4
  n_timesteps: 200000
  critic_warmup: 50000   # agent steps with the actor frozen: the value function learns the base first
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
    log_std_init: -3.0   # exploration std 0.05: a noisier reference costs the QP tracking and thrust
  env_wrapper:
    robust: full+lag       # the shield's barrier: full-mismatch term + thrust lag (0 collisions)
    action_repeat: 10      # one decision per 0.1 s; the shield still filters every 0.01 s
    actions: residual      # a reference offset (along-track, lateral) for the QP, per decision
    residual_base: qp      # the unified CLF-CBF-QP every physics step (train.qp_residual)
    qp_residual:           # train.qp_residual.QPResidualParams
      barrier: full+lag    # the QP's own barrier, as the benchmark row clf-cbf-qp/full+lag
      offset_max: [10.0, 20.0]  # m, along-track and lateral offset at |a| = 1
      # the QP tracks the level detour reference (margin 15 m): a = 0 finishes every case of
      # the validation suite (20261218) with a lower median pos RMSE than the QP on p_d
      detour: {mode: level, margin: 15.0, slope: 0.7, smooth: 4.0, guard: 12.0}
      detour_after_stuck: null  # the detour always (a stuck trigger never fired: README)
      deadband: 0.1        # |a_i| <= 0.1 is the base exactly (train.qp_residual.dead_zone)
    obstacles: 3           # obstacles per training episode, each placed by the randomisation
    episode_seconds: 420   # the whole path, so the progress feature covers [0, 1]
    max_cross_track: 40.0  # m: end hopeless episodes early
    intervention_penalty: 0.0
    action_penalty: 5.0    # training only: - 5 mean_i(a_i^2) per agent step (train.wrappers.ActionPenalty)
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
