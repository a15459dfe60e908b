preset: macph
scenario: communication
env: null
env_kwargs: {}
reward: own
env_phases: null
env_change: null
runs: 10
episodes: 60000
seed: 0
convention: mpe
envs_per_run: 1
n_agents: 3
episode_length: 25
change_points: null
change_scale: 1.0
phases: null
learning_starts: null
update_every: 100
updates_per_round: 1
eval_every: 500
greedy_eval_episodes: 10
checkpoint_every: 1000
save_buffers: false
threads: 1
device: cpu
tensorboard: true
learner:
  lr: 0.01
  gamma: 0.95
  tau: 0.01
  hidden: 64
  n_layers: 2
  activation: relu
  batch_size: 1024
  grad_clip: 0.5
  actor_reg: 0.001
  critic: central
  twin_critics: false
  policy_delay: 1
  target_noise: 0.0
  target_noise_clip: 0.5
  exploration: param_noise
  action: auto
  action_noise:
    sigma: 0.1
    sigma_end: null
    decay_steps: 0
  apsn:
    sigma0: 0.2
    sigma_des: 0.1
    alpha: 1.01
    sample: true
    distance: softmax
    layer_norm: false
  critic_loss: huber
  huber_delta: 1.0
  share_params: false
  precision: fp32
  compile: true
  update_threads: 0
  replay:
    kind: composite
    capacity: 1000000
    recent: 128
    alpha: 0.6
    beta0: 0.4
    eps: 1.0e-06
    weight_norm: batch
    recent_weight: joint
    staging: false
    priority_clip: 0.0
    new_priority: running_max
  reset:
    enabled: false
    every: 2000
  shrink_perturb:
    enabled: false
    every: 2000
    shrink: 0.4
    perturb: 0.1
  redo:
    enabled: false
    every: 1000
    tau: 0.025
    measure_every: 0
  ere:
    enabled: false
    eta0: 0.996
    c_min: 5000
    burst: 10
    anneal: true
  critic_layer_norm: false
  weight_decay:
    enabled: false
    coef: 0.01
    kind: decoupled
adapt:
  trigger: detector
  detect:
    kind: page_hinkley
    block: 10
    calibrate_from: 2000
    arm_at: 5000
    drift: 0.5
    threshold: 9.0
  reset:
  - none
  - none
  - none
  - none
  - none
  - all
  - all
  - all
  - all
  - all
  replay:
  - empty
  - empty
  - empty
  - empty
  - empty
  - empty
  - empty
  - empty
  - empty
  - empty
  warmup:
  - false
  - false
  - false
  - false
  - false
  - true
  - true
  - true
  - true
  - true
  explore:
  - false
  - false
  - false
  - false
  - false
  - true
  - true
  - true
  - true
  - true
  library: false
