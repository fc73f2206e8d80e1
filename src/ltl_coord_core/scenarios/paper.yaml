# Paper scenario: Verginis & Dimarogonas, "Mode Switching Decentralized Multi-Agent Coordination
# under Local Temporal Logic Tasks", section IV (simulation results).
#
# Units: positions and lengths [m], times [s], inertia [kg], forces [N], angles [rad].
# Keys are checked: an unknown or duplicate key is an error, so a typo cannot go unnoticed.
# `{random: [lo, hi]}` draws uniformly in [lo, hi) from a stream seeded by simulation.seed,
# the agent id and the parameter name (independent of the order of agents in this file).
name: paper
description: Section IV of the paper, N = 5 spheres in R^3, four points of interest, 1000 s.

# Points of interest c_k: name -> [x, y, z] [m].
points:
  c1: [10, 10, 10]
  c2: [-5, 0, 5]
  c3: [5, -2, -7]
  c4: [0, -6, 2]

# Values shared by every agent unless the agent sets the key itself.
agent_defaults:
  radius: 1.0            # r_i: bounding radius of the agent sphere [m]
  d_con: 4.0             # d_con,i: sensing radius [m]; must exceed max_j (r_i + r_j)
  # B_i = b_i I_3 [kg], b_i drawn in (1, 2) as in the paper; a scalar or a 3x3 list also works.
  inertia: {random: [1.0, 2.0]}
  # g_i [N]: a vector [N], or {acceleration: [..]} [m/s^2] meaning g_i = B_i a. The paper gives
  # no value; the control law compensates g_i exactly, so this only exercises that term.
  gravity: {acceleration: [0.0, 0.0, -9.81]}
  # Uncertainty f_i = alpha_i ||x_i|| sin(w1 t + w2) v_i (paper section IV); known to the
  # simulator only. w1 [rad/s] and w2 [rad] drawn in (1, 2) as in the paper. The paper does not
  # give alpha_i [1/s]; we draw it in (1, 2) like the other parameters.
  uncertainty:
    alpha: {random: [1.0, 2.0]}
    w1: {random: [1.0, 2.0]}
    w2: {random: [1.0, 2.0]}
  # Known bound of Assumption 1: fbar_i(x_i) = fbar_scale ||x_i||. Then
  # ||f_i|| <= alpha_i ||x_i|| ||v_i|| = a_i fbar_i(x_i) ||v_i|| with the unknown a_i = alpha_i / fbar_scale.
  fbar_scale: 1.0

# Per agent: id (positive integer), priority (distinct integers, normalised to 1..N by rank;
# priority 1 is active first), initial_position x_i(0) [m], labels (point -> services available
# there, L_i), optional services (Psi_i; default: every service in labels), formula (LTL task over
# the provided services, syntax of `ltl-coord buchi`). The formulas are the readings of the
# paper's tasks consistent with its published plans.
agents:
  - id: 1
    priority: 1
    initial_position: [0.0, 0.0, 0.0]
    labels: {c1: [r1], c2: [b1], c3: [g1], c4: [m1]}
    formula: "G F (r1 & X (g1 & X (m1 & X b1)))"
  - id: 2
    priority: 2
    initial_position: [-2.1, -2.3, 2.0]
    labels: {c1: [r2], c2: [b2], c3: [g2], c4: [m2]}
    formula: "F m2 & G F r2 & G F b2"
  - id: 3
    priority: 3
    initial_position: [1.3, 1.3, 1.5]
    labels: {c1: [r3], c2: [b3], c3: [g3], c4: [m3]}
    formula: "F m3 & G F r3 & G F b3"
  - id: 4
    priority: 4
    initial_position: [-2.0, 3.25, 2.2]
    labels: {c1: [r4], c2: [b4], c3: [g4], c4: [m4]}
    formula: "G F (g4 & X (b4 & X (m4 & X g4)))"
  - id: 5
    priority: 5
    initial_position: [2.0, 2.4, -0.15]
    labels: {c1: [r5], c2: [b5], c3: [g5], c4: [m5]}
    formula: "r5 & G F b5 & G F (m5 & X g5)"

# Controller gains (paper section IV), equal for every agent and edge.
gains:
  mu_c: 3.0              # mu_c,i: goal attraction gamma_i = mu_c (x_i - c_i) [N/m]
  mu: 25.0               # mu_i: velocity damping [N s/m]
  mu_a: 0.1              # mu_a,i: adaptation gain, d/dt a_hat_i = mu_a fbar_i(x_i) ||v_i||^2
  mu_con: 0.1            # mu_con,m: connectivity barrier gain (initial edges)
  mu_col: 0.1            # mu_col,m: collision barrier gain (all pairs)
  # Saturation values of the barrier functions beta_col, beta_con ("any positive constant").
  beta_col_bar: 1.0
  beta_con_bar: 1.0
  beta: 1.0              # plan synthesis: minimise prefix_cost + beta * suffix_cost

simulation:
  duration: 1000.0       # [s]
  control_period: 0.01   # T: u_i held constant over [kT, (k+1)T) [s]
  # Fixed RK4 sub-step [s]; control_period must be an integer multiple of it. Halving it to
  # 0.005 s changed the positions by at most 7.4e-9 m over the first 250 s (measured).
  integration_step: 0.01
  seed: 1                # seeds every {random: [lo, hi]} draw
  a_hat0: 0.0            # a_hat_i(t0), initial adaptation estimate
