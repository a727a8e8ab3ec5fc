task: stand-dance
algo: ppo
robot: cyberdog2
num_envs: 256
iterations: 3000
seed: 0
device: cpu
torch_threads: 1
save_interval: 50
run_dir: results/cpu/runs/stand-dance/ppo/seed0-soles
env:
  num_envs: 256
  seed: 0
  sim_threads: 1
  episode_length_s: 20.0
  history: 3
  control:
    decimation: 4
    swing_lag_substeps: 6
    stance_lag_substeps: 1
    swing_height: null
    action_clip: 100.0
  randomization:
    enabled: true
    friction:
    - 1.0
    - 3.0
    restitution:
    - 0.0
    - 0.4
    added_mass:
    - -0.5
    - 0.5
    com_offset_xz:
    - -0.01
    - 0.01
    joint_friction:
    - 0.03
    - 0.08
    joint_damping:
    - 0.02
    - 0.06
    link_masses: true
    link_mass:
      hip:
      - 0.0
      - 0.1
      thigh:
      - -0.05
      - 0.05
      calf:
      - -0.05
      - 0.05
      foot:
      - -0.01
      - 0.01
    gain_factor:
    - 0.8
    - 1.2
    push_interval_s: 5.0
    push_velocity: 0.2
    observation_noise: true
  rewards:
    feet_slip: -0.4
    feet_clearance: -300.0
    collision: -2.0
    torque_limits: -0.01
    rear_air: -0.5
    action_rate: -0.03
    action_q_diff: -1.0
    dof_vel: -0.0001
    dof_acc: -2.5e-07
    dof_pos_limits: -10.0
    foot_shift: -50.0
    tracking_lin_vel: 0.8
    tracking_ang_vel: 0.5
    upright: 1.2
    lift_up_linear: 0.8
    tilt_rate: 0.0
    com_over_feet: 0.0
  reward_curriculum:
    enabled: true
    initial: 0.1
    step: 0.2
    threshold: 0.2
    every_steps: 200
  allow_contact_steps: 30
  terminations:
    contact_force: 1.0
    joint_limit_margin: 0.08726646259971647
    joint_limit_after_step: 3
    early_window_start: 4
    rear_foot_height: 0.06
    joint_jump: 0.3
  joint_vel_scale: 0.0
  restart_from_standing: 0.5
  assist:
    kp: 0.0
    kd: 0.0
    gate_cos: 0.5
    every_steps: 24
    step: 0.02
    lower_above: 0.5
    raise_below: 0.25
  gravity_relief:
    share: 0.0
    every_steps: 24
    step: 0.02
    lower_above: 0.5
    raise_below: 0.25
  gait_prior:
    thigh: 0.0
    calf: 0.0
    ramp_steps: 20
  rear_toe_length: 0.08
  rear_toe_width: 0.06
  eval_mode: false
  ood_orientation_deg: 0.0
  friction: null
  added_mass: null
  push_velocity: null
  armature: null
  physics:
    timestep: null
    integrator: null
    cone: null
    solver: null
    iterations: null
    ls_iterations: null
    impratio: null
    noslip_iterations: null
    solimp: null
  engine: mujoco
  commands:
    v_x:
    - -0.3
    - 0.3
    v_y:
    - 0.0
    - 0.0
    heading_offset:
    - -1.5707963267948966
    - 1.5707963267948966
    resample_s: 10.0
    v_x_step: 0.1
    curriculum: true
    curriculum_step: 0.2
    curriculum_limit: 1.0
    curriculum_threshold: 0.8
    grow_lateral: false
    fixed: null
  upright_lean: 0.2
  tilt_rate_gate_cos: 0.7
  com_over_feet_width: 0.05
  com_over_feet_gate_cos: 0.7
ppo:
  num_steps_per_env: 24
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  gamma: 0.995
  lam: 0.95
  value_loss_coef: 1.0
  use_clipped_value_loss: true
  entropy_coef: 0.01
  learning_rate: 0.001
  max_grad_norm: 1.0
  schedule: adaptive
  desired_kl: 0.01
  init_noise_std: 1.0
model:
  hidden_dims:
  - 256
  - 128
  - 64
  activation: elu
koopman:
  kind: cdae
  latent_multiplier: 3
  constant_observable: true
  hidden_dims:
  - 128
  - 128
  - 128
  - 128
  activation: elu
  horizon: 5
  normalize: true
  loss:
    norm: squared
    w_sr: 1.0
    w_lp: 1.0
    w_sp: 1.0
  learning_rate: 0.001
  minibatches_per_iteration: 8
  batch_size: 256
  replay_capacity: 100000
  alpha: 0.6
  eps: 1.0e-06
  beta_start: 0.4
  beta_end: 1.0
  beta_anneal_iterations: null
  save_replay: true
  background_update: true
  seed: 0
  predict_action: sampled
