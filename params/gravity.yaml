# The main job: the stable preset (params/stable.yaml) with gravity on. This is the default of
# `make demo`, `hyperarm demo` and the launch file, because the paper is about gravitational
# compensation. `hyperarm certify gravity`: spectral abscissa -0.247 1/s, 0 unstable modes.
#
#  arm.gravity_model  none -> sine   h = rho_g (l - s) sin q: the weight of the arm beyond s,
#               with the slope measured from the vertical (hyperarm_sim/physics/gravity.py).
#  arm.rho_g    0 -> 2.0 N/m   Section 4 gives no rho g. 2 N/m makes the gravity moment of the
#               whole arm about its base, rho_g l^2 / 2 = 1 N m, about a quarter of the
#               paper's tendon moment |tau_d| = 3.8 N m: a load the law has to work against,
#               not one that dominates it. The bound (2.4) is then eta = rho_g l = 2, which
#               takes 2 of the 18.3 of margin that (3.4) has without gravity.
#
# What gravity changes: the loop rests at q* with max |q*| = 1.42 rad instead of 1.84, the
# steady e at that rest point is -0.0093 rad m (`hyperarm certify gravity --json`:
# closed_loop_final_e; `hyperarm simulate gravity --duration 20` ends at -0.00934), and after
# the first second the observed ratio ||h(q)|| / ||q|| runs between 0.23 and 1.01, below
# eta = 2 (over DDS, `hyperarm demo` reports 0.996 at most). The certificate linearises at
# q*, not at q = 0: there
# cos q* falls to 0.15, so the gravity stiffness h'(q*) is a fraction of h'(0) (see
# docs/REPRODUCTION.md).
#
# tau_limit 18.85 N m = EI kappa_max with kappa_max = 4 pi rad/m, as in params/stable.yaml; the
# run peaks at 11.55 N m (at t = 0), so the limit never acts.
/**:
  ros__parameters:
    arm:
      length: 1.0
      inertia_density: 1.0
      bending_stiffness: 1.5
      damping: 0.5
      elastic: 3.375
      rho_g: 2.0
      gravity_model: sine
    grid:
      nodes: 101
/**/hyperarm_sim:
  ros__parameters:
    dt: 0.001
    control_period: 0.001
    initial:
      amplitude: 0.0
      wavenumber: 0.0
    safe_moment: -3.8      # held when commands go stale: tau_d
    tau_limit: 18.85       # EI kappa_max, kappa_max = 4 pi rad/m (see the top)
    command_timeout: 0.1
    recovery_window: 2.03  # `hyperarm certify gravity`: 2.031 s, rounded down
/**/hyperarm_controller:
  ros__parameters:
    k1: 18.0
    k2: 2.0
    tau_d: -3.8
    desired:
      amplitude: 1.8
      wavenumber: 1.5
    tau_limit: 18.85       # the same: both nodes enforce it
    enforce_gain_conditions: true
