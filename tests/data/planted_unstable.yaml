# Two agents, a 0.2 s zero-order hold with a stiff goal gain: the sampled loop leaves the barrier's
# basin and the pair's edge or contact invariant breaks (tests/test_campaign.py, test_inprocess.py).
name: planted-unstable
points: {far: [30.0, 0.0, 0.0]}
agent_defaults:
  radius: 1.0
  d_con: 4.0
  inertia: 1.0
  gravity: [0.0, 0.0, 0.0]
  uncertainty: {alpha: 0.0, w1: 1.0, w2: 1.0}
  fbar_scale: 1.0
agents:
  - {id: 1, priority: 1, initial_position: [0.0, 0.0, 0.0], labels: {far: [a1]}, formula: "F a1"}
  - {id: 2, priority: 2, initial_position: [-3.0, 0.0, 0.0], labels: {far: [a2]}, formula: "F a2"}
gains: {mu_c: 20.0, mu: 1.0, mu_a: 0.1, mu_con: 0.1, mu_col: 0.1, beta_col_bar: 1.0, beta_con_bar: 1.0}
simulation: {duration: 20.0, control_period: 0.2, integration_step: 0.2, seed: 0}
