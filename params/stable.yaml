# Section 4 with the fewest changes that make the full closed loop certified stable
# (`hyperarm certify stable`: spectral abscissa -0.25 1/s, 0 unstable modes). Two changes:
#
#  arm.damping  -0.5 -> +0.5   b < 0 feeds energy into every mode: each of the arm's
#               bending modes grows like exp(-b t / 2 I_rho) = exp(0.25 t), and no
#               boundary law acting through the smooth weighted output can damp the
#               high ones. A physical damper dissipates, b > 0; same magnitude kept.
#  arm.elastic  15 -> 3.375    Section 4 says q_d = 1.8 cos(1.5 s) is a stationary state;
#               that needs EI q_d'' + c q_d = 0, i.e. c = 1.5^2 EI = 3.375. With c = 15 the
#               zero dynamics of the output (the shapes with e = 0) have an unstable real
#               mode at +2.22 1/s whatever k1 and k2 are; it turns stable for c < 8.95.
#
# tau_d stays -3.8, the paper's value. The stationary moment of q_d is EI q_d'(l) = -4.04,
# so e settles at +0.0131 rad m instead of 0 (the certificate predicts it).
#
# tau_limit 18.85 N m, not in the paper (which states no actuator limit): the moment
#               EI kappa_max that bends the tip to kappa_max = 4 pi rad/m, a full turn over
#               its last 0.5 m. The certified run peaks at 11.55 N m (at t = 0), so the limit
#               never acts on it and the certificate, a linearisation, still holds; any command
#               beyond it is clipped, so no command can push the arm out of its envelope.
/**:
  ros__parameters:
    arm:
      length: 1.0
      inertia_density: 1.0
      bending_stiffness: 1.5
      damping: 0.5
      elastic: 3.375
      rho_g: 0.0
      gravity_model: none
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
    recovery_window: 2.38  # `hyperarm certify stable`: 2.382 s, rounded down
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
