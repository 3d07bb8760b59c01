# The controller node (swingup_controller.config.ControllerConfig), SI units and radians.
# The one home of these values: ControllerConfig() and the node's declared defaults read
# them from this file (installed to share/swingup_controller/config), so a change here is
# the whole change. The bar (bar.*) comes from bar.yaml. Under /** with the controller.*
# prefix so that a command-line -p controller.x:=... (also a /** entry) overrides it, which
# a node-named section would not. Floats keep a decimal point: ROS refuses an integer
# literal for a double parameter.
/**:
  ros__parameters:
    controller:
      # Energy law, eq. (18), and the initial impact, eqs. (20)-(21)
      gain: 80.0                    # m s^-1 J^-1, Gamma (paper Sec. V)
      impact: 5.0                   # m/s^2, delta (paper Sec. V)
      impact_duration_s: 0.02       # s, Delta t of the impact (Algorithm 1 line 5)
      law: compensated              # compensated (eq. 18 + friction compensation, bleed) | paper
      compensation_cos_min: 0.2     # 1, floor of |cos phi| in the friction compensation
      energy_bias: 0.01             # 1, compensated law aims at E_d + this x 2 m g l
      bleed_window_rad: 0.3490658503988659  # rad (20 deg), angle before the goal where the jaws bleed the bias
      # nu measured from the swing's own energy balance (beyond the paper, which knows nu):
      # used once it departs from bar.nu by more than the band (the measurement's error on
      # the nominal bar is < 1 %, so within the band the runs are exactly the bar file's)
      friction_learning: true
      friction_learning_band: 0.25  # 1, |nu_measured / bar.nu - 1| beyond which it is used
      # The bar identified on the robot before each regrasp (issue 13, beyond the paper,
      # which knows m, I, l): the probe of config/identification.yaml, then the regrasp
      # planned with the identified bar from where the probe left it; false: bar.yaml as is.
      # Off by default for now: the fit (~0.2 s of CPU, 2.8 s of wall on a loaded 2-core
      # machine) runs in a worker process while the bar is held clamped, and in a fresh
      # test run the DDS bag recorder's liveliness lapsed during it (the episode's bag was
      # reported lost). scripts/demo --identify turns it on.
      identify: false
      accel_limit: 40.0             # m/s^2, limit on the commanded pivot acceleration
      # The arm's limits (beyond the paper): urdf = the UR5's joint velocity/effort limits
      # bound every command (speed within the posture's maximum, room to stop, torque);
      # none = the paper's ideal arm (today's law exactly)
      arm_limits: urdf              # urdf | none
      speed_margin: 0.9             # 1, fraction of each joint's velocityLimit the law may use
      effort_margin: 0.9            # 1, fraction of each joint's effortLimit the law may use
      # Goal ellipse, eq. (22): (phi - phi_d)^2 + (w phi_dot)^2 <= epsilon^2
      tolerance: 0.005              # rad, epsilon
      velocity_weight_s: 0.02       # s, w
      # Gripper, eq. (11) and Algorithm 1 lines 11-12
      slip_model: physical          # physical (m (a_COM - g)) | paper (m a_COM); as sim.physical_reaction
      grip_margin: 1.0              # 1, factor on the eq. (11) swing grip force
      clamp_margin: 1.2             # 1, factor on |tau_t| / gamma of the clamp (line 11)
      brake_decel: 20.0             # m/s^2, largest brake deceleration (line 12)
      max_normal_force: 100.0       # N per jaw, as sim.max_normal_force
      stick_velocity: 0.01          # rad/s, |theta_dot| below which the bar counts as stuck
      escape_tolerance: 0.03490658503988659  # rad (2 deg), clamp lost the bar beyond this after the catch
      rest_velocity: 1.0e-4         # m/s, |pivot velocity| below which the arm is at rest
      # Timing and supervision
      control_period_s: 0.001       # s, one lockstep step (as sim.control_dt)
      lost_state_periods: 1.5       # 1, a state later than this many periods is a lost state
      free_running: false           # true: states may skip steps (the plant holds the last
                                    # command, as a robot driver does); false: lockstep
      timeout_s: 3.0                # s (sim), impact to catch
      settle_timeout_s: 2.0         # s (sim), catch to DONE
      # Pitch selection, Algorithm 1 line 1, eqs. (23)-(26)
      lambda_rad: 0.17453292519943295        # rad (10 deg), lambda of eq. (24)
      min_energy_gap: 0.05          # 1, least |E_d - E_o| / (2 m g l)
      reach_limit_m: 0.35           # m, largest |x - x_0| of the pivot either way
      pitch_step_rad: 0.08726646259971647    # rad (5 deg), candidate grid
      pitch_rollouts: 72            # 1, model rollouts tried at most
      # State estimator before Algorithm 1 (swingup_controller.estimator), beyond the paper
      estimator: none               # none (measured state as is) | ekf (Kalman filter, eq. 3 model)
      estimator_theta_std: 0.001    # rad, std of the measured theta
      estimator_rate_std: 0.0       # rad/s, std of the measured theta_dot fused; 0 = not used
      estimator_accel_std: 20.0     # rad/s^2, process noise: unmodelled angular acceleration
      estimator_disturbance_std: 10.0  # rad/s^2/sqrt(s), random walk of the disturbance state
      estimator_latency_s: 0.0      # s, known sensing latency predicted through (whole periods)
