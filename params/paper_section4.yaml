# Section 4 of the paper, verbatim: l = 1, I_rho = 1, EI = 1.5, b = -0.5, c = 15,
# q_d(s) = 1.8 cos(1.5 s), tau_d = -3.8, k1 = 18, k2 = 2, q(0, s) = q_t(0, s) = 0.
# The paper gives no rho g for Section 4, so gravity is off here.
# `hyperarm certify paper_section4` shows this closed loop is NOT stable (docs/REPRODUCTION.md).
#
# tau_limit 18.85 N m is not in the paper, which states no actuator limit: EI kappa_max, the
# moment that bends the tip to kappa_max = 4 pi rad/m. A bounded actuator does not save this
# loop (the arm itself is unstable with b < 0): it diverges whatever the moment.
/**:
  ros__parameters:
    arm:
      length: 1.0
      inertia_density: 1.0
      bending_stiffness: 1.5
      damping: -0.5
      elastic: 15.0
      rho_g: 0.0
      gravity_model: none
    grid:
      nodes: 101
/**/hyperarm_sim:
  ros__parameters:
    dt: 0.001              # CFL limit at 101 nodes: 0.01 / sqrt(1.5) = 8.2 ms
    control_period: 0.001  # 1 kHz
    initial:
      amplitude: 0.0       # q(0, s) = 0
      wavenumber: 0.0
    safe_moment: -3.8      # held when commands go stale: tau_d
    tau_limit: 18.85       # EI kappa_max, kappa_max = 4 pi rad/m (see the top)
    command_timeout: 0.1
    recovery_window: 0.0   # not stable, no rest point (`hyperarm certify paper_section4`)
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
