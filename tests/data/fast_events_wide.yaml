# The fast-events team (fast_events.yaml) with d_con 8 m instead of 4 m: for the realtime restart
# test. While a killed agent is away (1-10 s wall) the simulator holds its last command; with
# d_con 4 m that stale force broke edge (1, 2) once in a suite run, 0.66 s sim after the kill. The
# test checks the restart logic, not what a stale command does, so this copy gives the edges room.
name: fast_events_wide
description: N = 3, short hops, a goal event about every 0.3 s, d_con 8 m.

points:
  a1: [0.0, 0.8, 0.0]
  b1: [0.0, -0.8, 0.0]
  a2: [3.0, 0.8, 0.0]
  b2: [3.0, -0.8, 0.0]
  a3: [6.0, 0.8, 0.0]
  b3: [6.0, -0.8, 0.0]

agent_defaults:
  radius: 0.5
  d_con: 8.0
  inertia: 1.5
  gravity: [0.0, 0.0, 0.0]
  uncertainty: {alpha: 0.5, w1: 1.0, w2: 0.0}
  fbar_scale: 1.0

agents:
  - id: 1
    priority: 1
    initial_position: [0.0, 0.0, 0.0]
    labels: {a1: [p1], b1: [q1]}
    formula: "G F p1 & G F q1"
  - id: 2
    priority: 2
    initial_position: [3.0, 0.0, 0.0]
    labels: {a2: [p2], b2: [q2]}
    formula: "G F p2 & G F q2"
  - id: 3
    priority: 3
    initial_position: [6.0, 0.0, 0.0]
    labels: {a3: [p3], b3: [q3]}
    formula: "G F p3 & G F q3"

gains:
  mu_c: 20.0
  mu: 10.0
  mu_a: 0.1
  mu_con: 0.1
  mu_col: 0.1
  beta_col_bar: 1.0
  beta_con_bar: 1.0
  beta: 1.0

simulation:
  duration: 10.0
  control_period: 0.01
  integration_step: 0.01
  seed: 1
  a_hat0: 0.0
