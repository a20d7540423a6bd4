# Remark 3 of the paper: the describing-function study, I_rho = 0.001 kg m^2,
# EI = 1.2 N m^3 (sic; N m^2 dimensionally), b = 0.06 N m s/rad. Those are the only constants
# Remark 3 gives. The rest is not stated there and is taken from Section 4: l = 1, the desired
# shape and the gains k1 = 18, k2 = 2. Remark 3 uses no c, so c = 0. Its gravity enters only as
# the describing-function gain h_G1 = 0.85 (3.27), not as a rho g, so gravity is off here.
# Bending waves run at sqrt(EI / I_rho) = 34.6 m/s: the CFL limit at 101 nodes is 0.29 ms,
# so the step is 0.25 ms, four per 1 ms control period.
# tau_limit 15.08 N m is not in the paper: EI kappa_max = 1.2 x 4 pi, the moment that bends
# the tip to kappa_max = 4 pi rad/m. The closed loop peaks at 10.93 N m, so it never acts.
/**:
  ros__parameters:
    arm:
      length: 1.0
      inertia_density: 0.001
      bending_stiffness: 1.2
      damping: 0.06
      elastic: 0.0
      rho_g: 0.0
      gravity_model: none
    grid:
      nodes: 101
/**/hyperarm_sim:
  ros__parameters:
    dt: 0.00025
    control_period: 0.001
    initial:
      amplitude: 0.0
      wavenumber: 0.0
    safe_moment: -3.8      # held when commands go stale: tau_d
    tau_limit: 15.08       # EI kappa_max, kappa_max = 4 pi rad/m (see the top)
    command_timeout: 0.1
    recovery_window: .inf  # past the 10 s searched (`hyperarm certify describing_function`)
/**/hyperarm_controller:
  ros__parameters:
    k1: 18.0
    k2: 2.0
    tau_d: -3.8
    desired:
      amplitude: 1.8
      wavenumber: 1.5
    tau_limit: 15.08       # the same: both nodes enforce it
    enforce_gain_conditions: true
