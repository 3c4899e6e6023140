# Built-in scenario 'two_link_output_feedback' (`ofnmpc run --scenario two_link_output_feedback`).
#
# two_link from the rotor encoders y = (θ1, θ2): one extended high-gain
# observer per channel (e = 0.01, α = (15, 6), β = (12, 14, 1), the single
# link's saturation levels per channel), (ẑ, x̂)(0) = (0.8, −0.2, 0, 0, 0.8,
# −0.2, 0, 0), σ̂(0) = 0; radau3 at 5e-6 as for the single link's output
# feedback.
#
# Every field is written out; a scenario file of your own needs only the
# fields it changes (on top of the built-in its `name` gives).

name: two_link_output_feedback
plant: !TwoLink
  m1: 1.0
  m2: 1.0
  l1: 1.0
  l2: 1.0
  lc1: 0.5
  lc2: 0.5
  I1: 0.08333333333333333
  I2: 0.08333333333333333
  J1: 1.0
  J2: 1.0
  k1: 100.0
  k2: 100.0
  g0: 9.81
controller:
  Q:
  - [8.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  - [0.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  - [0.0, 0.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  - [0.0, 0.0, 0.0, 8.0, 0.0, 0.0, 0.0, 0.0]
  - [0.0, 0.0, 0.0, 0.0, 8.0, 0.0, 0.0, 0.0]
  - [0.0, 0.0, 0.0, 0.0, 0.0, 8.0, 0.0, 0.0]
  - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 8.0, 0.0]
  - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 8.0]
  R:
  - [0.35, 0.0]
  - [0.0, 0.35]
  Tp: 0.2
  N: 20
  delta: 0.01
  rk4_substeps: 1
  u_max: 20.0
  x_max: [1.5, 1.5, 5.0, 5.0, 1.5, 1.5, 5.0, 5.0]
  terminal_set: ellipsoid
  terminal_box: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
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
  initial_estimate: [0.8, -0.2, 0.0, 0.0, 0.8, -0.2, 0.0, 0.0, 0.0, 0.0]
X0: [0.5, -0.5, 0.0, 0.0, 0.5, -0.5, 0.0, 0.0]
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
