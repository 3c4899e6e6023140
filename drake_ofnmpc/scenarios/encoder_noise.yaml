# Built-in scenario 'encoder_noise' (`ofnmpc run --scenario encoder_noise`).
#
# output_feedback read by a 10 kHz rotor encoder: held white noise of σ = 1e-5
# rad every 1e-4 s on y (seed 0). The noise drives σ̂ past its saturation
# level in ~40 % of the samples, and those kinks, not the observer's linear
# response to each sample, set the step count; the fastest integration
# measured (benchmarks/noise.py) is then the explicit Bogacki–Shampine 3 at
# 1e-3 with the integrator resolving the noise response itself (direct): 25 s
# for 5 s, the cost 2.3 % off scipy's Radau over 0.5 s. It is what
# `uncertainty.noise_integration: auto` chooses for this noise in any
# scenario; it is set here explicitly.
#
# Every field is written out; a scenario file of your own needs only the
# fields it changes (on top of the built-in its `name` gives).

name: encoder_noise
plant: !FlexibleJoint
  J_l: 1.0
  J_r: 1.0
  Mgl: 9.8
  k: 100.0
controller:
  Q:
  - [8.0, 0.0, 0.0, 0.0]
  - [0.0, 8.0, 0.0, 0.0]
  - [0.0, 0.0, 8.0, 0.0]
  - [0.0, 0.0, 0.0, 8.0]
  R:
  - [0.35]
  Tp: 0.2
  N: 20
  delta: 0.01
  rk4_substeps: 1
  u_max: 20.0
  x_max: [1.5, 1.5, 1.5, 1.5]
  terminal_set: box
  terminal_box: [0.5, 1.0, 0.5, 1.0]
  terminal_penalty: true
  kappa_fraction: 0.5
  terminal_alpha: certified
  soft_constraints: true
  slack_weight: 10000.0
  slack_l2_weight: 0.0
  penalty: component
  feasibility_tol: 1.0e-05
  mode: converged
  solver: sqp
  solver_options: {}
  condensed_qp: true
  rti_preparation: true
  sqp_max_iterations: 10
  sqp_tolerance: 1.0e-08
  sqp_line_search: true
  delay: 0.0
  delay_compensation: false
observer:
  e: 0.01
  alpha: [15.0, 6.0]
  beta: [12.0, 14.0, 1.0]
  sat_z1: 5.0
  sat_z2: 5.0
  sat_sigma: 70.0
  sat_x1: .inf
  sat_x2: .inf
  initial_estimate: [0.9, 0.0, 0.9, 0.0, 0.0]
X0: [0.5, 0.0, 0.5, 0.0]
duration: 5.0
simulator:
  integration_scheme: bogacki_shampine3
  max_step_size: 0.01
  accuracy: 0.001
  use_error_control: true
  start_time: 0.0
  target_realtime_rate: 0.0
  publish_every_time_step: false
restart_integrator: true
dynamics: symbolic
uncertainty:
  disturbance_offset: 0.0
  disturbance_amplitude: 0.0
  disturbance_frequency: 0.0
  disturbance_start: 0.0
  noise_std: 1.0e-05
  noise_period: 0.0001
  noise_bandwidth: 0.0
  noise_seed: 0
  split_noise_response: false
  noise_integration: auto
faults:
  solver_failure_start: 0.0
  solver_failure_end: 0.0
  measurement_nan_start: 0.0
  measurement_nan_end: 0.0
  dropout_start: 0.0
  dropout_end: 0.0
