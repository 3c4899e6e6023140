# Built-in scenario 'output_feedback' (`ofnmpc run --scenario output_feedback`).
#
# The thesis's chapter 4.5 loop: Table 4.1, figures 4.1-4.4. Output feedback
# from y = x1 through the extended high-gain observer. The observer is stiff
# (eigenvalues to ~1e5 rad/s at e = 0.01): radau3 with error control at 5e-6,
# restarted at every sample; X to ~5e-6 and X̂ to ~5e-5 of the scipy reference
# in the converged and rti loops (benchmarks/integrators.py); 1e-5 reaches
# 1e-4 in X̂ in the rti loop.
#
# Every field is written out; a scenario file of your own needs only the
# fields it changes (on top of the built-in its `name` gives).

name: output_feedback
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
  integration_scheme: radau3
  max_step_size: 0.01
  accuracy: 5.0e-06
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
  noise_std: 0.0
  noise_period: 0.001
  noise_bandwidth: 0.0
  noise_seed: 0
  split_noise_response: true
  noise_integration: auto
faults:
  solver_failure_start: 0.0
  solver_failure_end: 0.0
  measurement_nan_start: 0.0
  measurement_nan_end: 0.0
  dropout_start: 0.0
  dropout_end: 0.0
