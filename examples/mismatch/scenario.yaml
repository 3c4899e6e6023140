# Output feedback with model mismatch on a user's system: the simulated plant
# is chain3.py:plant, the controller and the observer use chain3.py:model
# (paths relative to this file's folder).
#
#   ofnmpc run --scenario examples/mismatch/scenario.yaml
name: chain3_mismatch
plant: !UserSystem             # what is simulated
  module: chain3.py
  function: plant
model: !UserSystem             # what the controller and the observer use
  module: chain3.py
  function: model
controller:
  Q: [[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]]
  R: [[0.1]]
  Tp: 1.0
  N: 20
  delta: 0.05
  u_max: 10.0
  x_max: [3.0, 3.0, 3.0, 3.0, 3.0]
  terminal_set: ellipsoid
  mode: rti
observer:
  e: 0.05
  beta: [4.0, 6.0, 4.0, 1.0]   # r = 3: four gains, (s + 1)^4
  sat_sigma: 20.0
X0: [0.3, 0.0, 0.2, 0.0, 0.0]
duration: 10.0
geometry:                      # how animation.html and --meshcat draw it
  model_file: chain3.urdf      # relative to this file's folder
  positions:                   # (rotor, pendulum) = (x1, z1)
    - [0, 0, 1, 0, 0]
    - [1, 0, 0, 0, 0]
  planar: true
